#include "gonio/motion/safety.h"

#include <cmath>
#include <numbers>
#include <sstream>

namespace gonio::drivers {

namespace {
constexpr double kDeg = std::numbers::pi / 180.0;
constexpr AxisRole kRoles[] = {AxisRole::turntable, AxisRole::camera_elevation, AxisRole::light_azimuth,
                               AxisRole::light_elevation};
}  // namespace

std::string why_beyond_soft_limits(const AxisConfig& axis, double position) {
  if (!std::isfinite(position)) return axis.name + ": target is not a finite number";
  if (position >= axis.soft_min && position <= axis.soft_max) return {};
  std::ostringstream s;
  s << axis.name << " would go to " << position / kDeg << " deg, beyond the soft limits [" << axis.soft_min / kDeg
    << ", " << axis.soft_max / kDeg << "] deg";
  return s.str();
}

std::string why_unsafe(const RigConfig& rig, const GantryKinematics& kinematics, const Joints& joints) {
  for (AxisRole r : kRoles)
    if (auto why = why_beyond_soft_limits(rig.axis(r), joints[r]); !why.empty()) return why;
  const double sep = kinematics.forward(joints).separation();
  if (!(sep >= rig.min_separation)) {
    std::ostringstream s;
    s << "the arms would be " << sep / kDeg << " deg apart, less than the minimum " << rig.min_separation / kDeg
      << " deg";
    return s.str();
  }
  return {};
}

}  // namespace gonio::drivers
