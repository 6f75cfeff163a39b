#include "gonio/motion/kinematics.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>

#include <Eigen/Geometry>

namespace gonio::drivers {

namespace {

constexpr double kPi = std::numbers::pi;

Eigen::Matrix3d rz(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

// The angle equivalent to `a` (modulo a full turn) nearest `near` among those within the axis's
// soft limits, or nearest `near` outright where none is (the safety check then refuses it).
double nearest_turn(double a, double near, double soft_min, double soft_max) {
  const double base = a + 2 * kPi * std::round((near - a) / (2 * kPi));
  double best = base;
  bool inside = false;
  for (int k = -3; k <= 3; ++k) {
    const double c = base + 2 * kPi * k;
    if (c < soft_min || c > soft_max) continue;
    if (!inside || std::abs(c - near) < std::abs(best - near)) best = c;
    inside = true;
  }
  return best;
}

// Distance c along unit d from the centre to where an arm of radius r pivoting at (0, 0, h)
// reaches: |c d - (0, 0, h)| = r.
double reach_along(const Eigen::Vector3d& d, double h, double r) {
  const double b = d.z() * h;
  return b + std::sqrt(std::max(0.0, b * b - h * h + r * r));
}

// How an arm reaches a world point w: its turn about z (the arm's plane holds the pivot axis;
// the mount sits `side` beside that plane) and its tilt, or why it cannot.
struct ArmAngles {
  double turn, tilt;
};
std::variant<ArmAngles, std::string> arm_angles(const char* what, const Eigen::Vector3d& w, double h, double r,
                                                double side) {
  std::ostringstream s;
  s.precision(4);
  s << std::fixed;
  const double rho = std::hypot(w.x(), w.y());
  if (rho < std::abs(side)) {
    s << "the " << what << " position lies " << rho << " m from the turntable's axis; its mount sits " << std::abs(side)
      << " m beside the arm";
    return s.str();
  }
  const double in_plane = std::sqrt(rho * rho - side * side), z = w.z() - h;
  const double from_pivot = std::hypot(in_plane, z);
  if (std::abs(from_pivot - r) > 1e-6 * std::max(1.0, r)) {
    s << "the " << what << " position lies " << std::hypot(rho, z) << " m from its arm's pivot; the arm reaches "
      << std::hypot(r, side) << " m";
    return s.str();
  }
  return ArmAngles{std::atan2(w.y(), w.x()) - std::atan2(side, in_plane), std::atan2(z, in_plane)};
}

// An arm's mount in world coordinates: turned by `turn`, tilted by `tilt`.
Eigen::Vector3d arm_mount(double turn, double tilt, double h, double r, double side) {
  return rz(turn) * Eigen::Vector3d(r * std::cos(tilt), side, h + r * std::sin(tilt));
}

}  // namespace

double RigPose::separation() const {
  return std::acos(std::clamp(camera_in_object.normalized().dot(light_in_object.normalized()), -1.0, 1.0));
}

double& Joints::operator[](AxisRole r) {
  switch (r) {
    case AxisRole::turntable:
      return turntable;
    case AxisRole::camera_elevation:
      return camera_elevation;
    case AxisRole::light_azimuth:
      return light_azimuth;
    case AxisRole::light_elevation:
      return light_elevation;
  }
  return turntable;
}
double Joints::operator[](AxisRole r) const {
  return const_cast<Joints&>(*this)[r];
}

GantryKinematics::GantryKinematics(const RigConfig& rig)
    : camera_{rig.camera_radius, rig.camera_pivot_height, rig.camera_side_offset},
      light_{rig.light_radius, rig.light_pivot_height, rig.light_side_offset},
      turntable_{rig.axis(AxisRole::turntable).soft_min, rig.axis(AxisRole::turntable).soft_max},
      light_azimuth_{rig.axis(AxisRole::light_azimuth).soft_min, rig.axis(AxisRole::light_azimuth).soft_max} {}

RigPose GantryKinematics::forward(const Joints& j) const {
  const Eigen::Vector3d cam_world =
      arm_mount(0.0, j.camera_elevation, camera_.pivot_height, camera_.radius, camera_.side_offset);
  const Eigen::Vector3d light_world =
      arm_mount(j.light_azimuth, j.light_elevation, light_.pivot_height, light_.radius, light_.side_offset);
  const Eigen::Matrix3d object_from_world = rz(-j.turntable);
  RigPose pose;
  pose.camera_in_object = object_from_world * cam_world;
  pose.light_in_object = object_from_world * light_world;
  const Eigen::Vector3d z = (-pose.camera_in_object).normalized();
  const Eigen::Vector3d hint = std::abs(z.z()) < 0.99 ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitX();
  const Eigen::Vector3d x = z.cross(hint).normalized(), y = z.cross(x);
  pose.camera_from_object.row(0) = x.transpose();
  pose.camera_from_object.row(1) = y.transpose();
  pose.camera_from_object.row(2) = z.transpose();
  return pose;
}

std::variant<Joints, std::string> GantryKinematics::inverse(const Eigen::Vector3d& camera, const Eigen::Vector3d& light,
                                                            const Joints& near) const {
  if (!camera.allFinite() || !light.allFinite()) return std::string("a position is not finite");
  Joints j;
  // The turntable brings the camera into the camera arm's reach (its plane at world azimuth 0).
  const auto cam = arm_angles("camera", camera, camera_.pivot_height, camera_.radius, camera_.side_offset);
  if (auto* why = std::get_if<std::string>(&cam)) return *why;
  const bool cam_on_axis = std::hypot(camera.x(), camera.y()) <= 1e-12;  // any turn will do
  j.turntable = cam_on_axis
                    ? near.turntable
                    : nearest_turn(-std::get<ArmAngles>(cam).turn, near.turntable, turntable_.min, turntable_.max);
  j.camera_elevation = std::get<ArmAngles>(cam).tilt;
  const Eigen::Vector3d light_world = rz(j.turntable) * light;
  const auto lamp = arm_angles("light", light_world, light_.pivot_height, light_.radius, light_.side_offset);
  if (auto* why = std::get_if<std::string>(&lamp)) return *why;
  j.light_elevation = std::get<ArmAngles>(lamp).tilt;
  j.light_azimuth =
      std::hypot(light_world.x(), light_world.y()) <= 1e-12
          ? near.light_azimuth
          : nearest_turn(std::get<ArmAngles>(lamp).turn, near.light_azimuth, light_azimuth_.min, light_azimuth_.max);
  return j;
}

Eigen::Vector3d GantryKinematics::camera_along(const Eigen::Vector3d& d) const {
  const Eigen::Vector3d u = d.stableNormalized();  // no overflow to zero for |d| beyond 1e154
  return reach_along(u, camera_.pivot_height, std::hypot(camera_.radius, camera_.side_offset)) * u;
}

Eigen::Vector3d GantryKinematics::light_along(const Eigen::Vector3d& d) const {
  const Eigen::Vector3d u = d.stableNormalized();  // no overflow to zero for |d| beyond 1e154
  return reach_along(u, light_.pivot_height, std::hypot(light_.radius, light_.side_offset)) * u;
}

}  // namespace gonio::drivers
