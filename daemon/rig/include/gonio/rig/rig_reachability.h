#pragma once
// What the planner may ask of a particular gantry: a view is reachable when the arms can put
// the camera and the light along its directions with every joint inside its soft limits and
// the arms apart by the minimum separation. Joins planner and drivers, so it lives here.

#include <memory>
#include <optional>
#include <string>
#include <variant>
#include "gonio/device/rig_config.h"
#include "gonio/motion/kinematics.h"

#include "gonio/planner/search.h"

namespace gonio::rig {

class RigReachability final : public planner::Reachability {
 public:
  explicit RigReachability(drivers::RigConfig rig);
  std::string why_unreachable(const planner::View& view) const override;
  double min_elevation() const override { return min_; }
  double max_elevation() const override { return max_; }
  // The joints that take the view, choosing among equivalent turns those nearest `near`; or
  // nullopt where it is unreachable.
  std::optional<drivers::Joints> joints(const planner::View& view, const drivers::Joints& near = {}) const;
  const drivers::GantryKinematics& kinematics() const { return kinematics_; }
  const drivers::RigConfig& rig() const { return rig_; }

 private:
  std::variant<drivers::Joints, std::string> solve(const planner::View& view, const drivers::Joints& near = {}) const;
  drivers::RigConfig rig_;
  drivers::GantryKinematics kinematics_;
  double min_, max_;
};

// The rig's time to take a view: the axes' trapezoidal moves (concurrent, as Gantry::move_time)
// from the joints of the view before, or from `start`, plus a fixed capture time.
class RigMotionTime final : public planner::MotionTime {
 public:
  RigMotionTime(std::shared_ptr<const RigReachability> reach, drivers::Joints start, double capture_seconds);
  double seconds(const planner::View* from, const planner::View& to) const override;

 private:
  std::shared_ptr<const RigReachability> reach_;
  drivers::Joints start_;
  double capture_;
};

}  // namespace gonio::rig
