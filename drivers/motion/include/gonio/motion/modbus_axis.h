#pragma once
// One motion axis on a Modbus drive, as a device with a lifecycle:
//   configured -> (home) -> ready <-> moving;  any fault -> fault;  e-stop -> estopped;
//   clear() returns from fault or estopped to configured or ready.
// Errors never escape as crashes: they move the axis into fault, with a message, and throw
// AxisFault to the caller of that operation.

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

#include "gonio/device/device_error.h"
#include "gonio/device/rig_config.h"
#include "gonio/motion/modbus_link.h"

namespace gonio::drivers {

enum class AxisState { configured, homing, ready, moving, fault, estopped };
const char* to_string(AxisState s);

class AxisFault : public DeviceError {
 public:
  explicit AxisFault(const std::string& what) : DeviceError(DeviceKind::motion, what) {}
};

struct AxisReading {
  double position = 0;  // radians
  bool enabled = false, homed = false, moving = false, in_position = false, fault = false;
  bool limit_low = false, limit_high = false, quick_stopped = false;
  int fault_code = 0;
};

class ModbusAxis {
 public:
  ModbusAxis(AxisConfig config, std::shared_ptr<ModbusLink> link);

  const AxisConfig& config() const { return c_; }
  const std::string& name() const { return c_.name; }
  AxisState state() const { return state_; }
  const std::string& fault_message() const { return fault_; }
  double target() const { return target_; }

  // Reads position and status; a drive fault moves the axis into fault. Retry::after_timeout
  // asks once more after a timeout (ModbusLink::query): for readings outside motion.
  enum class Retry { never, after_timeout };
  AxisReading read(Retry retry = Retry::never);
  // Takes over the drive as it is: a drive that reports itself homed (it keeps its reference)
  // makes the axis ready. Its reading is a query (Retry::after_timeout).
  void sync();
  void enable();
  // Starts homing; poll() reports when it is done.
  void home();
  // Starts a move to `position` (radians) with velocity and acceleration limits (rad/s,
  // rad/s^2; the axis's maximum where 0 or larger). Needs a homed, ready axis and a target
  // within the soft limits; otherwise refuses with nothing sent.
  void start_move(double position, double velocity = 0, double acceleration = 0);
  // Advances homing or a move: true once done (homed; in position within the tolerance with the
  // read-back agreeing). A drive fault, lost link or exceeded deadline is a fault.
  bool poll();
  // The deadline of the move in progress, seconds from its start.
  double deadline() const { return deadline_; }
  void stop();
  void quick_stop();  // and latch: the axis stays estopped until clear()
  // Sends the quick stop only, changing nothing here: safe to call from another thread while
  // the owner moves the axis (the drive latches it; the owner sees it at its next read()).
  // Through ModbusLink::write_urgent: with the link down it makes one connection attempt and
  // never waits out a reconnect's back-off. A link error is swallowed: callers latch the
  // e-stop all the same.
  void halt() const;
  void clear();

  // Why a target would be refused by start_move, naming the axis (empty: it would not): the
  // soft limits (why_beyond_soft_limits, the last guard before the wire), then why_not_ready().
  std::string why_refused(double position) const;
  // Why the axis cannot take any move now: in fault, e-stopped, not homed, homing (empty: it can).
  std::string why_not_ready() const;
  // Why a move (or homing) to `position` is refused while a limit switch is pressed, naming the
  // switch: after a trip and a clear only motion away from it is allowed, until the drive
  // reports the switch released (empty: allowed). As of the last read().
  std::string why_towards_switch(double position) const;
  std::int64_t counts(double radians) const;
  double radians(std::int64_t counts) const;

 private:
  [[noreturn]] void fault(const std::string& why);
  void control(std::uint16_t bits);

  AxisConfig c_;
  std::shared_ptr<ModbusLink> link_;
  AxisState state_ = AxisState::configured;
  std::string fault_;
  double target_ = 0.0, deadline_ = 0.0;
  double started_ = 0.0;  // steady-clock seconds at the move's start
  bool homed_ = false;
  // The limit switches and position as the last read() reported them.
  bool limit_low_ = false, limit_high_ = false;
  double position_ = 0.0;
};

// Duration of a trapezoidal move of `distance` with velocity and acceleration limits.
double trapezoid_time(double distance, double velocity, double acceleration);

}  // namespace gonio::drivers
