#include "gonio/motion/modbus_axis.h"

#include "gonio/base/log.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <sstream>

#include "gonio/motion/safety.h"

namespace gonio::drivers {

namespace {
constexpr double kDeg = std::numbers::pi / 180.0;
double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
std::string deg(double r) {
  std::ostringstream s;
  s.precision(6);
  s << r / kDeg << " deg";
  return s.str();
}
}  // namespace

const char* to_string(AxisState s) {
  switch (s) {
    case AxisState::configured:
      return "configured";
    case AxisState::homing:
      return "homing";
    case AxisState::ready:
      return "ready";
    case AxisState::moving:
      return "moving";
    case AxisState::fault:
      return "fault";
    case AxisState::estopped:
      return "estopped";
  }
  return "?";
}

double trapezoid_time(double distance, double v, double a) {
  distance = std::abs(distance);
  if (distance == 0.0) return 0.0;
  if (distance >= v * v / a) return distance / v + v / a;  // reaches cruise speed
  return 2.0 * std::sqrt(distance / a);
}

ModbusAxis::ModbusAxis(AxisConfig config, std::shared_ptr<ModbusLink> link)
    : c_(std::move(config)), link_(std::move(link)) {}

std::int64_t ModbusAxis::counts(double r) const {
  return std::llround(r * c_.counts_per_radian);
}
double ModbusAxis::radians(std::int64_t n) const {
  return static_cast<double>(n) / c_.counts_per_radian;
}

void ModbusAxis::fault(const std::string& why) {
  state_ = AxisState::fault;
  fault_ = why;
  throw AxisFault("axis '" + c_.name + "': " + why);
}

AxisReading ModbusAxis::read(Retry retry) {
  const RegisterProfile& p = c_.profile;
  auto get = [&](int address, int count, std::uint16_t* out) {
    if (retry == Retry::after_timeout)
      link_->query(c_.unit, address, count, out);
    else
      link_->read(c_.unit, address, count, out);
  };
  // One request for position, status and fault code where they lie close together.
  const int first = std::min({p.actual_position, p.status, p.fault_code});
  const int last = std::max({p.actual_position + p.words(), p.status + 1, p.fault_code + 1});
  std::uint16_t block[64] = {}, pos[2] = {}, status = 0, code = 0;
  try {
    if (last - first <= 64) {
      get(first, last - first, block);
      std::copy(block + (p.actual_position - first), block + (p.actual_position - first) + p.words(), pos);
      status = block[p.status - first];
      code = block[p.fault_code - first];
    } else {
      get(p.actual_position, p.words(), pos);
      get(p.status, 1, &status);
      get(p.fault_code, 1, &code);
    }
  } catch (const LinkError& e) {
    if (state_ == AxisState::moving || state_ == AxisState::homing)
      fault(std::string("link lost during motion: ") + e.what());
    throw;
  }
  AxisReading r;
  r.position = radians(p.decode(pos));
  r.enabled = status & p.enabled;
  r.homed = status & p.homed;
  r.moving = status & p.moving;
  r.in_position = status & p.in_position;
  r.fault = status & p.fault;
  r.limit_low = status & p.limit_low;
  r.limit_high = status & p.limit_high;
  r.fault_code = code;
  r.quick_stopped = status & p.quick_stopped;
  limit_low_ = r.limit_low;
  limit_high_ = r.limit_high;
  position_ = r.position;
  if (r.quick_stopped && state_ != AxisState::fault) state_ = AxisState::estopped;
  if (r.fault && state_ != AxisState::fault && state_ != AxisState::estopped)
    fault("drive fault " + std::to_string(code) + (r.limit_low || r.limit_high ? " (limit switch)" : ""));
  return r;
}

void ModbusAxis::sync() {
  const AxisReading r = read(Retry::after_timeout);
  homed_ = r.homed;
  if (state_ == AxisState::configured && homed_) state_ = AxisState::ready;
}

void ModbusAxis::control(std::uint16_t bits) {
  try {
    link_->write(c_.unit, c_.profile.control, 1, &bits);
  } catch (const LinkError& e) {
    fault(e.what());
  }
}

void ModbusAxis::enable() {
  if (state_ == AxisState::fault || state_ == AxisState::estopped)
    throw AxisFault("axis '" + c_.name + "' is " + to_string(state_) + ": clear it first");
  control(c_.profile.enable);
}

void ModbusAxis::home() {
  if (state_ == AxisState::fault || state_ == AxisState::estopped)
    throw AxisFault("axis '" + c_.name + "' is " + to_string(state_) + ": clear it first");
  if (auto why = why_towards_switch(c_.home_position); !why.empty()) throw AxisFault("homing refused: " + why);
  control(c_.profile.enable);
  control(c_.profile.enable | c_.profile.home);
  state_ = AxisState::homing;
  started_ = now();
  // Homing runs to the switch and back at most across the whole travel, twice.
  deadline_ = 2.0 * trapezoid_time(c_.soft_max - c_.soft_min, c_.max_velocity, c_.max_acceleration) + 1.0;
}

std::string ModbusAxis::why_refused(double position) const {
  if (auto why = why_beyond_soft_limits(c_, position); !why.empty()) return why;
  if (auto why = why_not_ready(); !why.empty()) return "axis '" + c_.name + "': " + why;
  return why_towards_switch(position);
}

std::string ModbusAxis::why_towards_switch(double position) const {
  const bool high = limit_high_ && position > position_, low = limit_low_ && position < position_;
  if (!high && !low) return {};
  return "axis '" + c_.name + "': the " + (high ? "high" : "low") + " limit switch is pressed: " + deg(position) +
         " is towards it from " + deg(position_) + "; only motion away from it (" + (high ? "below" : "above") + " " +
         deg(position_) + ") is allowed until the switch is released";
}

std::string ModbusAxis::why_not_ready() const {
  if (state_ == AxisState::fault) return "the axis is in fault (" + fault_ + "): clear it first";
  if (state_ == AxisState::estopped) return "the axis is e-stopped: clear it first";
  if (!homed_) return "the axis is not homed";
  if (state_ == AxisState::homing) return "the axis is homing";
  return {};
}

void ModbusAxis::start_move(double position, double velocity, double acceleration) {
  if (auto why = why_refused(position); !why.empty()) throw AxisFault(why);
  const RegisterProfile& p = c_.profile;
  // Whole register steps, rounded down so no command exceeds the maxima (the configuration
  // makes sure one step does not).
  auto steps = [&](double requested, double max, double unit) {
    const double rate = (requested > 0 && requested < max) ? requested : max;
    return std::max<std::int64_t>(1, static_cast<std::int64_t>(std::floor(rate * c_.counts_per_radian / unit + 1e-9)));
  };
  const std::int64_t v_steps = steps(velocity, c_.max_velocity, p.velocity_unit);
  const std::int64_t a_steps = steps(acceleration, c_.max_acceleration, p.acceleration_unit);
  // A drive whose target write starts the move must be enabled before it (after a clear it is not).
  if (!p.start) control(p.enable);
  std::uint16_t regs[2];
  try {
    p.encode(v_steps, regs, p.velocity_width);
    link_->write(c_.unit, p.velocity, RegisterProfile::words(p.velocity_width), regs);
    p.encode(a_steps, regs, p.acceleration_width);
    link_->write(c_.unit, p.acceleration, RegisterProfile::words(p.acceleration_width), regs);
    if (p.position_band >= 0) {
      p.encode(std::max<std::int64_t>(1, counts(c_.tolerance)), regs);
      link_->write(c_.unit, p.position_band, p.words(), regs);
    }
    // Last: on drives without a start bit this write starts the move.
    p.encode(counts(position), regs);
    link_->write(c_.unit, p.target_position, p.words(), regs);
  } catch (const std::exception& e) {
    fault(e.what());
  }
  if (p.start) {  // the start bit's rising edge latches the target
    control(p.enable);
    control(p.enable | p.start);
  }
  const AxisReading r = read();
  target_ = position;
  started_ = now();
  const double v = static_cast<double>(v_steps) * p.velocity_unit / c_.counts_per_radian;
  const double a = static_cast<double>(a_steps) * p.acceleration_unit / c_.counts_per_radian;
  deadline_ = 1.5 * trapezoid_time(position - r.position, v, a) + 0.5;
  state_ = AxisState::moving;
}

bool ModbusAxis::poll() {
  if (state_ != AxisState::moving && state_ != AxisState::homing) return state_ == AxisState::ready;
  const bool homing = state_ == AxisState::homing;
  const AxisReading r = read();
  if (homing) {
    if (r.homed && !r.moving) {
      homed_ = true;
      state_ = AxisState::ready;
      control(c_.profile.enable);
      return true;
    }
  } else if (r.in_position && !r.moving && std::abs(r.position - target_) <= c_.tolerance) {
    state_ = AxisState::ready;
    return true;
  }
  if (now() - started_ > deadline_) {
    halt();
    std::ostringstream s;
    s << (homing ? "homing" : "move") << " did not finish within " << deadline_ << " s (at " << deg(r.position)
      << (homing ? "" : ", target " + deg(target_)) << ")";
    fault(s.str());
  }
  return false;
}

void ModbusAxis::stop() {
  const RegisterProfile& p = c_.profile;
  if (p.stop) {
    control(p.enable | p.stop);
  } else if (state_ != AxisState::estopped && state_ != AxisState::fault) {  // a reset must not end those
    // Hold, reset while held (both edges: drives act on either) so the remaining travel is
    // cancelled rather than resumed, then release.
    control(p.enable | p.quick_stop);
    control(p.enable | p.quick_stop | p.fault_reset);
    control(p.enable | p.quick_stop);
    control(p.enable);
  }
  if (state_ == AxisState::moving || state_ == AxisState::homing)
    state_ = homed_ ? AxisState::ready : AxisState::configured;
}

void ModbusAxis::quick_stop() {
  halt();  // latched all the same if the link is down: the rig must not move before a clear
  state_ = AxisState::estopped;
}

void ModbusAxis::halt() const {
  // The drive stays enabled: holding torque keeps the arms where they stopped.
  const std::uint16_t bits = c_.profile.enable | c_.profile.quick_stop;
  try {
    link_->write_urgent(c_.unit, c_.profile.control, 1, &bits);
  } catch (const LinkError& e) {
    // Latched in the gantry all the same; it reaches the drive when the link is back (connect).
    base::logger("motion")->error("axis '{}': the quick stop did not reach the drive: {}", c_.name, e.what());
  }
}

void ModbusAxis::clear() {
  control(c_.profile.fault_reset);
  control(0);
  fault_.clear();
  state_ = AxisState::configured;
  const AxisReading r = read();
  homed_ = homed_ && r.homed;
  if (homed_) state_ = AxisState::ready;
}

}  // namespace gonio::drivers
