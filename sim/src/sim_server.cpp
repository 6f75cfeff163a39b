#include "gonio/sim/sim_server.h"

#include <netinet/in.h>
#include <sys/select.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <mutex>
#include <numbers>
#include <stdexcept>
#include <thread>

#include <modbus/modbus.h>

namespace gonio::sim {

namespace {

using Clock = std::chrono::steady_clock;
constexpr int kInjection = 32;  // per-axis fault-injection registers 32-34 (sim_server.h)
constexpr double kHardLimitMargin = 5.0 * std::numbers::pi / 180.0;  // end stops beyond the soft limits
constexpr double kStep = 1e-3;                                     // simulated seconds per integration step

// Fault codes gonio-sim reports in the fault register.
enum Fault : std::uint16_t { kNone = 0, kFollowing = 1, kDrive = 2, kLimit = 3 };

struct Axis {
  drivers::AxisConfig cfg;
  drivers::RegisterProfile p;  // the axis's own, from the configuration
  modbus_mapping_t* map = nullptr;
  double pos = 0;                // counts (actual)
  double commanded = 0;          // the profile's position (differs from pos when stalled)
  double target = 0;             // counts
  bool moving = false, homing = false, homed = false;
  bool stalled = false, limit_low = false, limit_high = false, quick_stopped = false;
  std::uint16_t fault = kNone;
  std::uint16_t last_control = 0;
  double hard_min = 0, hard_max = 0, following = 0, home = 0;

  double reg(int address, int bits) const { return static_cast<double>(p.decode(&map->tab_registers[address], bits)); }
  double band() const { return p.position_band >= 0 ? std::max(1.0, reg(p.position_band, p.width)) : 1.0; }

  // A move as the registers describe it (velocity and acceleration in the profile's units).
  void begin_commanded() {
    begin(reg(p.target_position, p.width), reg(p.velocity, p.velocity_width) * p.velocity_unit,
          reg(p.acceleration, p.acceleration_width) * p.acceleration_unit);
  }
  bool may_start() const { return (last_control & p.enable) && !(last_control & p.quick_stop) && !quick_stopped && !fault && homed; }

  // The move in progress: a trapezoid from rest at `from` to `target`, t seconds in.
  double from = 0, t = 0, vmax = 1, amax = 1;

  // A pressed limit switch lets the drive move only away from it: a move towards it is refused
  // with the limit fault (false).
  bool begin(double to, double v, double a) {
    if ((limit_high && to > commanded) || (limit_low && to < commanded)) {
      fault = kLimit;
      moving = homing = false;
      return false;
    }
    from = commanded;
    target = to;
    vmax = std::max(1.0, v);
    amax = std::max(1.0, a);
    t = 0;
    moving = target != commanded;
    return true;
  }

  // Distance covered after t seconds of a trapezoidal move of length D from rest.
  static double covered(double D, double v, double a, double t) {
    const double ta = v / a;
    if (D >= v * ta) {  // reaches cruise speed
      const double total = D / v + ta;
      if (t >= total) return D;
      if (t < ta) return 0.5 * a * t * t;
      if (t < total - ta) return 0.5 * a * ta * ta + v * (t - ta);
      return D - 0.5 * a * (total - t) * (total - t);
    }
    const double total = 2.0 * std::sqrt(D / a);
    if (t >= total) return D;
    if (t < 0.5 * total) return 0.5 * a * t * t;
    return D - 0.5 * a * (total - t) * (total - t);
  }

  void step(double dt) {
    if (!moving || fault) return;
    t += dt;
    const double D = std::abs(target - from);
    const double s = covered(D, vmax, amax, t);
    // Exactly the target once the distance is covered: from + D need not round back to it.
    commanded = s >= D ? target : from + (target >= from ? s : -s);
    if (!stalled) pos = commanded;
    if (std::abs(commanded - pos) > following) {
      fault = kFollowing;
      moving = homing = false;
    }
    // An end stop trips moving outwards; moving back (the only way a pressed switch allows)
    // releases it once the axis is inside its hard limit again.
    const double at = pos / cfg.counts_per_radian;
    const bool up = target > from;
    if ((at < hard_min && !up) || (at > hard_max && up)) {
      (at < hard_min ? limit_low : limit_high) = true;
      fault = kLimit;
      moving = homing = false;
    }
    if (limit_high && pos < from && at <= hard_max) limit_high = false;
    if (limit_low && pos > from && at >= hard_min) limit_low = false;
    if (moving && s >= D && pos == target) {
      moving = false;
      if (homing) {
        homing = false;
        homed = true;
      }
    }
  }

  // The control word's rising edges.
  void control(std::uint16_t w) {
    const std::uint16_t rising = w & ~last_control;
    last_control = w;
    if (rising & p.fault_reset) {
      // As real drives: the fault clears with a limit switch still pressed (the status keeps
      // the switch's bit), so that the axis can be moved off it; a stall persists.
      if (!stalled) fault = kNone;
      if (fault == kNone) commanded = pos;
      quick_stopped = false;
    }
    if (rising & p.quick_stop) quick_stopped = true;  // latches until a fault reset
    if (quick_stopped || (w & p.quick_stop)) {          // and holds while commanded
      moving = homing = false;
      commanded = pos;
      target = pos;
      return;
    }
    if (rising & p.stop) {
      // Halts where it is (the simulation does not ramp a stop down).
      moving = homing = false;
      commanded = pos;
      target = pos;
    }
    if (!(w & p.enable) || fault) return;
    if (rising & p.home) {
      if (begin(home, cfg.max_velocity * cfg.counts_per_radian, cfg.max_acceleration * cfg.counts_per_radian)) {
        homed = false;
        homing = true;
        moving = true;
        // Already at home: done at the next step.
      }
    }
    if ((rising & p.start) && may_start()) begin_commanded();
  }

  void publish() {
    std::uint16_t* r = map->tab_registers;
    p.encode(std::llround(pos), &r[p.actual_position]);
    std::uint16_t s = 0;
    if (last_control & p.enable) s |= p.enabled;
    if (homed) s |= p.homed;
    if (moving) s |= p.moving;
    if (!moving && homed && std::abs(pos - target) <= band()) s |= p.in_position;
    if (fault) s |= p.fault;
    if (limit_low) s |= p.limit_low;
    if (limit_high) s |= p.limit_high;
    if (quick_stopped) s |= p.quick_stopped;
    r[p.status] = s;
    r[p.fault_code] = fault;
  }
};

}  // namespace

struct SimServer::Impl {
  drivers::RigConfig rig;
  SimOptions o;
  modbus_t* ctx = nullptr;
  int listen_fd = -1, port = 0;
  std::vector<int> clients;
  std::vector<Axis> axes;
  modbus_mapping_t* control_map = nullptr;
  modbus_mapping_t* lamp_map = nullptr;  // the Modbus lamp, where there is one
  Clock::time_point start = Clock::now();
  double sim_time = 0;  // simulated seconds integrated so far
  Clock::time_point hang_until{};
  double reply_delay = 0;
  bool drop = false;
  bool lamp_failed = false;    // the lamp's unit answers every request with a device failure
  std::atomic<bool> camera_failed{false};
  std::atomic<bool> stopping{false};
  std::thread thread;
  std::vector<ReceivedTarget> targets;
  std::ofstream log;
  mutable std::mutex mutex;

  Axis* axis_by_name(const std::string& n) {
    for (auto& a : axes)
      if (a.cfg.name == n) return &a;
    throw std::invalid_argument("gonio-sim has no axis '" + n + "'");
  }
  Axis* axis_by_unit(int unit) {
    for (auto& a : axes)
      if (a.cfg.unit == unit) return &a;
    return nullptr;
  }

  void advance() {
    const double now = o.time_scale * std::chrono::duration<double>(Clock::now() - start).count();
    while (sim_time + kStep <= now) {
      for (auto& a : axes) a.step(kStep);
      sim_time += kStep;
    }
  }

  void close_client(int fd) {
    ::close(fd);
    clients.erase(std::remove(clients.begin(), clients.end(), fd), clients.end());
  }

  void handle(int fd) {
    modbus_set_socket(ctx, fd);
    std::uint8_t query[MODBUS_TCP_MAX_ADU_LENGTH];
    const int rc = modbus_receive(ctx, query);
    if (rc <= 0) {
      close_client(fd);
      return;
    }
    std::unique_lock lock(mutex);
    if (Clock::now() < hang_until) return;  // heard, not answered
    const double delay = reply_delay;
    const int unit = query[6];
    const int function = query[7];
    advance();
    Axis* axis = axis_by_unit(unit);
    modbus_mapping_t* map = axis ? axis->map
                                 : unit == kControlUnit                     ? control_map
                                 : (lamp_map && unit == rig.light.unit) ? lamp_map
                                                                            : nullptr;
    if (!map) {
      lock.unlock();
      modbus_reply_exception(ctx, query, MODBUS_EXCEPTION_GATEWAY_TARGET);
      return;
    }
    if (map == lamp_map && lamp_failed) {
      lock.unlock();
      modbus_reply_exception(ctx, query, MODBUS_EXCEPTION_SLAVE_OR_SERVER_FAILURE);
      return;
    }
    if (axis) axis->publish();
    if (delay > 0) std::this_thread::sleep_for(std::chrono::duration<double>(delay));  // the injected slowness
    if (modbus_reply(ctx, query, rc, map) < 0) {
      close_client(fd);
      return;
    }
    if (function != MODBUS_FC_WRITE_SINGLE_REGISTER && function != MODBUS_FC_WRITE_MULTIPLE_REGISTERS) return;
    const int address = (query[8] << 8) | query[9];
    const int count = function == MODBUS_FC_WRITE_SINGLE_REGISTER ? 1 : ((query[10] << 8) | query[11]);
    if (axis) {
      Axis& a = *axis;
      auto touched = [&](int reg, int n) { return address < reg + n && reg < address + count; };
      if (touched(a.p.target_position, a.p.words())) {
        const auto value = a.p.decode(&map->tab_registers[a.p.target_position]);
        targets.push_back({unit, value});
        if (log) log << a.cfg.name << " " << unit << " " << value << "\n" << std::flush;
        if (!a.p.start && a.may_start()) a.begin_commanded();  // drives whose target write starts the move
      }
      std::uint16_t* inject = &map->tab_registers[kInjection];
      if (touched(kInjection, 3)) {
        a.stalled = inject[0] != 0;
        if (inject[1]) a.fault = kDrive;
        if (inject[2]) {
          (inject[2] == 1 ? a.limit_low : a.limit_high) = true;
          a.fault = kLimit;
        }
        inject[1] = inject[2] = 0;
      }
      if (touched(a.p.control, 1)) a.control(map->tab_registers[a.p.control]);
      a.publish();
    } else if (map == control_map) {
      const std::uint16_t* r = control_map->tab_registers;
      if (r[0]) drop = true;
      if (r[1]) hang_until = Clock::now() + std::chrono::milliseconds(r[1]);
      reply_delay = r[2] / 1000.0;
      control_map->tab_registers[0] = control_map->tab_registers[1] = 0;
    }
  }

  void serve() {
    while (!stopping) {
      {
        std::lock_guard lock(mutex);
        if (drop) {
          for (int fd : clients) ::close(fd);
          clients.clear();
          drop = false;
        }
      }
      fd_set set;
      FD_ZERO(&set);
      FD_SET(listen_fd, &set);
      int top = listen_fd;
      for (int fd : clients) {
        FD_SET(fd, &set);
        top = std::max(top, fd);
      }
      timeval tv{0, 20000};  // wakes to notice stop() and dropped connections
      if (select(top + 1, &set, nullptr, nullptr, &tv) <= 0) continue;
      if (FD_ISSET(listen_fd, &set)) {
        const int fd = ::accept(listen_fd, nullptr, nullptr);
        if (fd >= 0) clients.push_back(fd);
      }
      for (int fd : std::vector<int>(clients))
        if (FD_ISSET(fd, &set)) handle(fd);
    }
  }
};

SimServer::SimServer(const drivers::RigConfig& rig, SimOptions options) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.rig = rig;
  m.o = options;
  if (!options.target_log.empty()) {
    m.log.open(options.target_log, std::ios::app);
    if (!m.log) throw std::runtime_error("cannot write the target log '" + options.target_log + "'");
  }
  for (const auto& c : rig.axes) {
    // The drivers know nothing of the simulator, so its reserved unit is refused here.
    if (c.unit == kControlUnit)
      throw std::runtime_error("simulated axis '" + c.name + "' is on unit " + std::to_string(kControlUnit) +
                               ", the simulator's control unit: give it another unit id");
    Axis a;
    a.cfg = c;
    a.p = c.profile;
    const drivers::RegisterProfile& p = a.p;
    const std::pair<int, int> used[] = {{p.target_position, p.words()}, {p.actual_position, p.words()},
                                        {p.velocity, drivers::RegisterProfile::words(p.velocity_width)},
                                        {p.acceleration, drivers::RegisterProfile::words(p.acceleration_width)},
                                        {p.control, 1}, {p.status, 1}, {p.fault_code, 1}, {p.position_band, p.words()}};
    int registers = kInjection + 3;
    for (auto [address, n] : used) {
      if (address < 0) continue;
      if (address < kInjection + 3 && kInjection < address + n)
        throw std::runtime_error("simulated axis '" + c.name + "': profile '" + p.name +
                                 "' uses registers 32-34, which the simulator keeps for fault injection");
      registers = std::max(registers, address + n);
    }
    a.hard_min = c.soft_min - kHardLimitMargin;
    a.hard_max = c.soft_max + kHardLimitMargin;
    // The end stops lie beyond the soft limits; the actual position must be reportable there.
    for (double end : {a.hard_min, a.hard_max}) {
      const double n = std::abs(end * c.counts_per_radian) + 1;
      if (n > (p.width == 16 ? 32767.0 : 2147483647.0))
        throw std::runtime_error("simulated axis '" + c.name + "': its end stops (5 deg beyond the soft limits) lie beyond the " +
                                 std::to_string(p.width) + "-bit position register of profile '" + p.name + "'");
    }
    a.map = modbus_mapping_new(0, 0, registers, 0);
    a.following = options.following_error * c.counts_per_radian;
    a.home = std::llround(c.home_position * c.counts_per_radian);
    a.publish();
    m.axes.push_back(a);
  }
  m.control_map = modbus_mapping_new(0, 0, 8, 0);
  if (rig.light.driver == "modbus") {
    if (rig.light.unit == kControlUnit)
      throw std::runtime_error("the simulated lamp's unit " + std::to_string(kControlUnit) + " is the simulator's control unit");
    m.lamp_map = modbus_mapping_new(0, 0, std::max(rig.light.switch_register, rig.light.intensity_register) + 1, 0);
    m.lamp_map->tab_registers[rig.light.intensity_register] = static_cast<std::uint16_t>(rig.light.intensity_full_scale);
  }
  m.ctx = modbus_new_tcp("127.0.0.1", options.port);
  if (!m.ctx) throw std::runtime_error("the simulator cannot set up Modbus TCP");
  m.listen_fd = modbus_tcp_listen(m.ctx, 16);
  if (m.listen_fd < 0)
    throw std::runtime_error("gonio-sim: cannot listen on 127.0.0.1:" + std::to_string(options.port) + ": " +
                             modbus_strerror(errno));
  sockaddr_in addr{};
  socklen_t len = sizeof addr;
  getsockname(m.listen_fd, reinterpret_cast<sockaddr*>(&addr), &len);
  m.port = ntohs(addr.sin_port);
}

SimServer::~SimServer() {
  stop();
  Impl& m = *impl_;
  for (int fd : m.clients) ::close(fd);
  if (m.listen_fd >= 0) ::close(m.listen_fd);
  if (m.ctx) modbus_free(m.ctx);
  for (auto& a : m.axes) modbus_mapping_free(a.map);
  modbus_mapping_free(m.control_map);
  if (m.lamp_map) modbus_mapping_free(m.lamp_map);
}

int SimServer::port() const { return impl_->port; }
void SimServer::start() { impl_->thread = std::thread([this] { impl_->serve(); }); }
void SimServer::run() { impl_->serve(); }
void SimServer::stop() {
  impl_->stopping = true;
  if (impl_->thread.joinable()) impl_->thread.join();
}

void SimServer::drop_connections() {
  std::lock_guard lock(impl_->mutex);
  impl_->drop = true;
}
void SimServer::hang_for(double s) {
  std::lock_guard lock(impl_->mutex);
  impl_->hang_until = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
}
void SimServer::set_reply_delay(double s) {
  std::lock_guard lock(impl_->mutex);
  impl_->reply_delay = s;
}
void SimServer::stall(const std::string& axis, bool stalled) {
  std::lock_guard lock(impl_->mutex);
  impl_->axis_by_name(axis)->stalled = stalled;
}
void SimServer::drive_fault(const std::string& axis, int code) {
  std::lock_guard lock(impl_->mutex);
  Axis* a = impl_->axis_by_name(axis);
  a->fault = static_cast<std::uint16_t>(code ? kDrive : kNone);
  if (!code) a->limit_low = a->limit_high = false;  // healthy again: no switch pressed either
  a->moving = a->homing = false;
  a->publish();
}
void SimServer::hit_limit(const std::string& axis, bool high) {
  std::lock_guard lock(impl_->mutex);
  Axis* a = impl_->axis_by_name(axis);
  (high ? a->limit_high : a->limit_low) = true;
  a->fault = kLimit;
  a->moving = a->homing = false;
  a->publish();
}
void SimServer::lamp_fault(bool failed) {
  std::lock_guard lock(impl_->mutex);
  impl_->lamp_failed = failed;
}
void SimServer::camera_fault(bool failed) { impl_->camera_failed = failed; }
bool SimServer::camera_failed() const { return impl_->camera_failed; }

drivers::Joints SimServer::joints() {
  std::lock_guard lock(impl_->mutex);
  impl_->advance();
  drivers::Joints j;
  for (const auto& a : impl_->axes) j[a.cfg.role] = a.pos / a.cfg.counts_per_radian;
  return j;
}

double SimServer::lamp() const {
  std::lock_guard lock(impl_->mutex);
  const Impl& m = *impl_;
  if (!m.lamp_map) return 1.0;
  const std::uint16_t* r = m.lamp_map->tab_registers;
  if (!r[m.rig.light.switch_register]) return 0.0;
  return std::min(1.0, static_cast<double>(r[m.rig.light.intensity_register]) / m.rig.light.intensity_full_scale);
}

std::vector<ReceivedTarget> SimServer::received_targets() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->targets;
}

}  // namespace gonio::sim
