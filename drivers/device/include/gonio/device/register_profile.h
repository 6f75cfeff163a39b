#pragma once
// How one motion axis is laid out in Modbus holding registers: where each quantity lives, how
// wide it is, and which bits of the control and status words mean what.

#include <cstdint>
#include <string>

namespace gonio::drivers {

struct RegisterProfile {
  std::string name;
  // Holding-register addresses (0-based).
  int target_position = 0, actual_position = 2, velocity = 4, acceleration = 6;
  int control = 8, status = 9, fault_code = 10;
  // Position, velocity and acceleration values: 16 or 32 bits, signed; for 32 bits, which
  // register holds the high word.
  int width = 32;
  bool high_word_first = true;
  // Velocity and acceleration may be laid out unlike positions: their own width, and their own
  // unit, in position counts per second (per second squared) per register step.
  int velocity_width = 32, acceleration_width = 32;
  double velocity_unit = 1.0, acceleration_unit = 1.0;
  // Where the drive takes its in-position window (counts, position width), written with the
  // axis's tolerance before each move; -1: the drive has none to set.
  int position_band = -1;
  // Control-word bits (as masks). Optional ones may be 0 (the drive has no such bit): start
  // (writing the target then starts the move), stop (a stop is then a quick stop released by a
  // fault reset, which cancels the remaining travel).
  std::uint16_t enable = 1u << 0, start = 1u << 1, home = 1u << 2, stop = 1u << 3, quick_stop = 1u << 4,
                fault_reset = 1u << 5;
  // Status-word bits (as masks); moving, the limit switches and quick_stopped are optional.
  // quick_stopped: the drive holds after a quick stop until a fault reset (the e-stop latch
  // lives in the drive, so every client sees it).
  std::uint16_t enabled = 1u << 0, homed = 1u << 1, moving = 1u << 2, in_position = 1u << 3, fault = 1u << 4,
                limit_low = 1u << 5, limit_high = 1u << 6, quick_stopped = 1u << 7;

  // gonio's own profile, which gonio-sim speaks (docs/drivers.md documents every register).
  static RegisterProfile gonio();
  // Registers a value of `bits` (16 or 32) occupies; positions by default.
  static int words(int bits) { return bits == 32 ? 2 : 1; }
  int words() const { return words(width); }
  // Value <-> registers, honouring width and word order. encode() throws std::out_of_range for
  // a value the width cannot hold.
  void encode(std::int64_t value, std::uint16_t* regs, int bits) const;
  std::int64_t decode(const std::uint16_t* regs, int bits) const;
  void encode(std::int64_t value, std::uint16_t* regs) const { encode(value, regs, width); }
  std::int64_t decode(const std::uint16_t* regs) const { return decode(regs, width); }
  std::string validate() const;
};

}  // namespace gonio::drivers
