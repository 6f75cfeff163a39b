#include "gonio/geometry/pinhole_camera.h"

#include <cmath>

#include "gonio/geometry/visibility.h"

namespace gonio::geometry {

PinholeCamera PinholeCamera::looking_at(const Eigen::Vector3d& eye, double fov, int width, int height) {
  PinholeCamera c;
  c.width = width;
  c.height = height;
  c.fx = c.fy = 0.5 * width / std::tan(0.5 * fov);
  c.cx = 0.5 * width;
  c.cy = 0.5 * height;
  return c.placed_at(eye);
}

PinholeCamera PinholeCamera::placed_at(const Eigen::Vector3d& eye) const {
  PinholeCamera c = *this;
  const LookAt view(eye);  // OpenCV axes: x right, y down, z forward
  c.camera_from_object.row(0) = view.right.transpose();
  c.camera_from_object.row(1) = (-view.up).transpose();
  c.camera_from_object.row(2) = view.forward.transpose();
  c.translation = -c.camera_from_object * eye;
  return c;
}

PinholeCamera PinholeCamera::relative_to(const Eigen::Vector3d& origin) const {
  PinholeCamera c = *this;
  c.translation += camera_from_object * origin;  // x_here = x_there + origin
  return c;
}

Eigen::Vector3d PinholeCamera::centre() const {
  return -camera_from_object.transpose() * translation;
}

Eigen::Vector3d PinholeCamera::ray(double u, double v) const {
  return (camera_from_object.transpose() * Eigen::Vector3d((u - cx) / fx, (v - cy) / fy, 1.0)).normalized();
}

bool PinholeCamera::distorted() const {
  for (double k : distortion)
    if (k != 0.0) return true;
  return false;
}

bool PinholeCamera::project(const Eigen::Vector3d& x_in_object, Eigen::Vector2d& pixel) const {
  const Eigen::Vector3d x = camera_from_object * x_in_object + translation;
  if (!(x.z() > 1e-9)) return false;
  double a = x.x() / x.z(), b = x.y() / x.z();
  if (distorted()) {
    const auto [k1, k2, p1, p2, k3] = distortion;
    const double r2 = a * a + b * b, radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
    const double da = a * radial + 2 * p1 * a * b + p2 * (r2 + 2 * a * a);
    const double db = b * radial + p1 * (r2 + 2 * b * b) + 2 * p2 * a * b;
    a = da;
    b = db;
  }
  pixel = {fx * a + cx, fy * b + cy};
  return true;
}

std::string PinholeCamera::validate() const {
  if (width < 1 || height < 1 || width > 16384 || height > 16384) return "image size must lie in [1, 16384]";
  if (!(fx > 0 && fy > 0) || !std::isfinite(fx) || !std::isfinite(fy)) return "focal lengths must be positive";
  if (!std::isfinite(cx) || !std::isfinite(cy)) return "the principal point must be finite";
  for (double k : distortion)
    if (!std::isfinite(k)) return "the distortion coefficients must be finite";
  if (!camera_from_object.allFinite() || !translation.allFinite()) return "the camera pose must be finite";
  if ((camera_from_object * camera_from_object.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-6)
    return "camera_from_object must be a rotation";
  if (!(translation.z() > 1.0)) return "the object's bounding sphere must lie entirely in front of the camera";
  return {};
}

}  // namespace gonio::geometry
