#include "gonio/device/register_profile.h"

#include <cmath>
#include <limits>
#include <stdexcept>

namespace gonio::drivers {

RegisterProfile RegisterProfile::gonio() {
  RegisterProfile p;
  p.name = "gonio";
  return p;
}

void RegisterProfile::encode(std::int64_t value, std::uint16_t* regs, int bits) const {
  if (bits == 16) {
    if (value < std::numeric_limits<std::int16_t>::min() || value > std::numeric_limits<std::int16_t>::max())
      throw std::out_of_range("value " + std::to_string(value) + " does not fit in 16 bits");
    regs[0] = static_cast<std::uint16_t>(static_cast<std::int16_t>(value));
    return;
  }
  if (value < std::numeric_limits<std::int32_t>::min() || value > std::numeric_limits<std::int32_t>::max())
    throw std::out_of_range("value " + std::to_string(value) + " does not fit in 32 bits");
  const auto u = static_cast<std::uint32_t>(static_cast<std::int32_t>(value));
  const auto hi = static_cast<std::uint16_t>(u >> 16), lo = static_cast<std::uint16_t>(u & 0xffff);
  regs[0] = high_word_first ? hi : lo;
  regs[1] = high_word_first ? lo : hi;
}

std::int64_t RegisterProfile::decode(const std::uint16_t* regs, int bits) const {
  if (bits == 16) return static_cast<std::int16_t>(regs[0]);
  const std::uint32_t hi = high_word_first ? regs[0] : regs[1], lo = high_word_first ? regs[1] : regs[0];
  return static_cast<std::int32_t>((hi << 16) | lo);
}

std::string RegisterProfile::validate() const {
  for (int w : {width, velocity_width, acceleration_width})
    if (w != 16 && w != 32) return "widths must be 16 or 32";
  if (!(velocity_unit > 0) || !(acceleration_unit > 0) || !std::isfinite(velocity_unit) ||
      !std::isfinite(acceleration_unit))
    return "velocity and acceleration units must be positive";
  for (int a : {target_position, actual_position, velocity, acceleration, control, status, fault_code})
    if (a < 0 || a > 65535) return "register addresses must lie in [0, 65535]";
  if (position_band < -1 || position_band > 65535) return "register addresses must lie in [0, 65535]";
  auto single = [](std::uint16_t b) { return b != 0 && (b & (b - 1)) == 0; };
  for (std::uint16_t b : {enable, home, quick_stop, fault_reset, enabled, homed, in_position, fault})
    if (!single(b))
      return "enable, home, quick stop and fault reset, and enabled, homed, in-position and fault, need one bit each";
  for (std::uint16_t b : {start, stop, moving, limit_low, limit_high, quick_stopped})
    if (b != 0 && !single(b)) return "each control and status bit must be a single bit";
  const std::uint16_t commands[] = {enable, start, home, stop, quick_stop, fault_reset};
  std::uint16_t seen = 0;
  for (std::uint16_t b : commands) {
    if (seen & b) return "two control commands share a bit";
    seen |= b;
  }
  return {};
}

}  // namespace gonio::drivers
