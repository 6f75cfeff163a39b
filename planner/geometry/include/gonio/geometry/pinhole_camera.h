#pragma once
// The camera model shared by the renderer (the virtual camera's truth) and the resampler (real
// frames into the atlas): pinhole intrinsics, Brown-Conrady distortion as OpenCV calibrates it,
// and a pose. Camera frame as in OpenCV: x right, y down, z forward;
// x_in_camera = camera_from_object * x_in_object + translation. Pixel (u, v) covers
// [u, u+1) x [v, v+1): pixel centres sit at +0.5.

#include <array>
#include <string>

#include <Eigen/Core>

namespace gonio::geometry {

struct PinholeCamera {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  // k1, k2, p1, p2, k3 (OpenCV's order); all 0 for an ideal lens.
  std::array<double, 5> distortion{};
  int width = 0, height = 0;
  Eigen::Matrix3d camera_from_object = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  // A camera at `eye` looking at the object-frame origin, z up, square pixels, horizontal
  // field of view `fov` (radians), no distortion.
  static PinholeCamera looking_at(const Eigen::Vector3d& eye, double fov, int width, int height);
  // The same intrinsics placed at `eye`, looking at the origin.
  PinholeCamera placed_at(const Eigen::Vector3d& eye) const;
  // The same camera in a frame whose origin lies at `origin` of this one (an object standing
  // off the rig's centre: the camera still looks where it looked).
  PinholeCamera relative_to(const Eigen::Vector3d& origin) const;
  Eigen::Vector3d centre() const;  // in the object frame
  // The unit ray through the undistorted pixel (u, v), in the object frame.
  Eigen::Vector3d ray(double u, double v) const;
  // Where an object-frame point lands in the (distorted) image; false behind the camera.
  bool project(const Eigen::Vector3d& x_in_object, Eigen::Vector2d& pixel) const;
  bool distorted() const;
  std::string validate() const;
};

// The frame of an object standing on the rig: positions in its bounding-sphere radii from its
// own centre, where the rig gives them in metres from its centre (the point the arms aim at).
// The simulator's renderer, the fit's resampling and the radiometric calibration all read a
// rig pose through it.
struct ObjectFrame {
  double radius = 1.0;                               // metres
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // the object's centre from the rig's, metres
  Eigen::Vector3d point(const Eigen::Vector3d& in_rig) const { return (in_rig - offset) / radius; }
  // `intrinsics` at `eye` (metres, in the rig's frame), aiming at the rig's centre.
  PinholeCamera camera(const PinholeCamera& intrinsics, const Eigen::Vector3d& eye) const {
    return intrinsics.placed_at(eye / radius).relative_to(offset / radius);
  }
};

}  // namespace gonio::geometry
