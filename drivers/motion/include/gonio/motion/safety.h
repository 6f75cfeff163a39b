#pragma once
// The rig's geometric safety check, a pure function of its configuration: every joint within its
// axis's soft limits and the arms at least min_separation apart. What the drives' state adds
// (e-stop, homing, faults) is Gantry::why_unsafe's; the planner's reachability asks this alone.

#include <string>

#include "gonio/device/rig_config.h"
#include "gonio/motion/kinematics.h"

namespace gonio::drivers {

// Why `position` (radians) is no target for `axis`, naming the axis: not a finite number, or
// beyond its soft limits ("camera_arm would go to 90 deg, beyond the soft limits [-10, 85] deg").
// Empty: it is within them.
std::string why_beyond_soft_limits(const AxisConfig& axis, double position);

// Why the rig may not go to `joints`: the first axis beyond its soft limits (as above), else
// "the arms would be 3 deg apart, less than the minimum 8 deg". Empty: it may. `kinematics` is
// the rig's own (it measures the separation).
std::string why_unsafe(const RigConfig& rig, const GantryKinematics& kinematics, const Joints& joints);

}  // namespace gonio::drivers
