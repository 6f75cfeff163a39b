#include "gonio/daemon/rig_reachability.h"

#include "gonio/drivers/safety.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace gonio::daemon {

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

std::variant<drivers::Joints, std::string> RigReachability::solve(const planner::View& v, const drivers::Joints& near) const {
  if (!v.camera.allFinite() || !v.light.allFinite() || !(v.camera.norm() > 0) || !(v.light.norm() > 0))
    return std::string("a position is not a finite, non-zero direction");
  const auto j = kinematics_.inverse(kinematics_.camera_along(v.camera), kinematics_.light_along(v.light), near);
  if (std::holds_alternative<std::string>(j)) return j;
  const drivers::Joints& joints = std::get<drivers::Joints>(j);
  if (auto why = drivers::why_unsafe(rig_, kinematics_, joints); !why.empty()) return why;
  return joints;
}

}  // namespace gonio::daemon
