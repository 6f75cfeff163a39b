#include "gonio/rig/rig_reachability.h"

#include "gonio/motion/modbus_axis.h"
#include "gonio/motion/safety.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace gonio::rig {

RigReachability::RigReachability(drivers::RigConfig rig) : rig_(std::move(rig)), kinematics_(rig_) {
  const auto& cam = rig_.axis(drivers::AxisRole::camera_elevation);
  const auto& light = rig_.axis(drivers::AxisRole::light_elevation);
  // The arms' tilt limits bound the elevations (exactly so with pivots level with the centre).
  min_ = std::max(-std::numbers::pi / 2, std::min(cam.soft_min, light.soft_min));
  max_ = std::min(std::numbers::pi / 2, std::max(cam.soft_max, light.soft_max));
}

std::optional<drivers::Joints> RigReachability::joints(const planner::View& v, const drivers::Joints& near) const {
  const auto j = solve(v, near);
  if (auto* joints = std::get_if<drivers::Joints>(&j)) return *joints;
  return std::nullopt;
}

std::string RigReachability::why_unreachable(const planner::View& v) const {
  const auto j = solve(v);
  if (auto* why = std::get_if<std::string>(&j)) return *why;
  return {};
}

std::variant<drivers::Joints, std::string> RigReachability::solve(const planner::View& v,
                                                                  const drivers::Joints& near) const {
  if (!v.camera.allFinite() || !v.light.allFinite() || !(v.camera.norm() > 0) || !(v.light.norm() > 0))
    return std::string("a position is not a finite, non-zero direction");
  const Eigen::Vector3d camera = kinematics_.camera_along(v.camera), light = kinematics_.light_along(v.light);
  const auto j = kinematics_.inverse(camera, light, near);
  if (std::holds_alternative<std::string>(j)) return j;
  const drivers::Joints& joints = std::get<drivers::Joints>(j);
  if (auto why = drivers::why_unsafe(rig_, kinematics_, joints); !why.empty()) {
    // The turn nearest `near` may lie past a soft limit that another turn of the same pose keeps
    // within (a turntable wound towards its end): that one, then.
    const auto plain = kinematics_.inverse(camera, light);
    if (const auto* other = std::get_if<drivers::Joints>(&plain))
      if (drivers::why_unsafe(rig_, kinematics_, *other).empty()) return *other;
    return why;
  }
  return joints;
}

RigMotionTime::RigMotionTime(std::shared_ptr<const RigReachability> reach, drivers::Joints start,
                             double capture_seconds)
    : reach_(std::move(reach)), start_(start), capture_(capture_seconds) {}

double RigMotionTime::seconds(const planner::View* from, const planner::View& to) const {
  drivers::Joints at = start_;
  if (from)
    if (auto j = reach_->joints(*from, start_)) at = *j;
  const auto target = reach_->joints(to, at);  // the turn nearest where the arms are, as the engine moves
  if (!target) return std::numeric_limits<double>::infinity();
  double t = 0.0;
  for (const auto& a : reach_->rig().axes)
    t = std::max(t, drivers::trapezoid_time((*target)[a.role] - at[a.role], a.max_velocity, a.max_acceleration));
  return t + capture_;
}

}  // namespace gonio::rig
