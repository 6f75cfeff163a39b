#pragma once
// Kinematics of the common BRDF gantry: a turntable under the object (about +z), a camera arm
// tilting in the world's xz plane (azimuth 0), and a light arm that turns about +z and tilts.
// Both arms pivot on the turntable's axis, at configured heights above the object's centre; a
// camera or lamp may be mounted beside its arm's plane (a side offset along the tilt axis,
// positive towards the arm's left seen from the pivot), aimed at the object's centre.
// The object frame turns with the turntable: x_in_object = Rz(-turntable) * x_in_world.

#include <string>
#include <variant>

#include <Eigen/Core>

#include "gonio/device/rig_config.h"

namespace gonio::drivers {

struct Joints {
  double turntable = 0, camera_elevation = 0, light_azimuth = 0, light_elevation = 0;  // radians
  double& operator[](AxisRole r);
  double operator[](AxisRole r) const;
  bool operator==(const Joints&) const = default;
};

struct RigPose {
  Eigen::Vector3d camera_in_object, light_in_object;  // metres
  // Angle between camera and light seen from the object's centre, radians.
  double separation() const;
  // Rotation of a camera at camera_in_object looking at the object's centre, z up in its
  // image: x_in_camera = camera_from_object * (x_in_object - camera_in_object).
  Eigen::Matrix3d camera_from_object;
};

class GantryKinematics {
 public:
  // Copies what it needs of `rig`: it may outlive it.
  explicit GantryKinematics(const RigConfig& rig);

  RigPose forward(const Joints& j) const;
  // Joint targets that put the camera and the light at these object-frame positions (metres),
  // choosing among equivalent turns the one nearest `near`; or why there is none. Soft limits
  // and separation are the Gantry's checks, not this.
  std::variant<Joints, std::string> inverse(const Eigen::Vector3d& camera, const Eigen::Vector3d& light,
                                            const Joints& near = {}) const;
  // Where the arms put the camera and the light along these directions from the object's
  // centre (what the planner chooses), in metres. A mount beside its arm reaches a sphere about
  // the pivot all the same, except within its side offset of the turntable's axis.
  Eigen::Vector3d camera_along(const Eigen::Vector3d& direction) const;
  Eigen::Vector3d light_along(const Eigen::Vector3d& direction) const;

 private:
  struct Arm {
    double radius, pivot_height, side_offset;  // metres, as in RigConfig
  };
  struct Limits {
    double min, max;  // soft limits, radians
  };
  Arm camera_, light_;
  Limits turntable_, light_azimuth_;  // to choose among equivalent turns
};

}  // namespace gonio::drivers
