#include "gonio/motion/gantry.h"

#include "gonio/base/log.h"

#include <chrono>
#include <cmath>
#include <thread>

#include "gonio/motion/safety.h"

namespace gonio::drivers {

namespace {
constexpr AxisRole kRoles[] = {AxisRole::turntable, AxisRole::camera_elevation, AxisRole::light_azimuth,
                               AxisRole::light_elevation};
// How often moving axes are polled: the drive is the clock, this only paces the questions.
constexpr auto kPollInterval = std::chrono::milliseconds(2);

// Marks the gantry busy for the scope of a move, homing or connect, for estop() from another
// thread: it then leaves the axes to this thread.
struct Busy {
  std::atomic<bool>& flag;
  explicit Busy(std::atomic<bool>& f) : flag(f) { flag = true; }
  ~Busy() { flag = false; }
};
}  // namespace

Gantry::Gantry(RigConfig rig)
    : rig_(std::move(rig)), kinematics_(rig_), link_(std::make_shared<ModbusLink>(rig_.connection)) {
  for (AxisRole r : kRoles) axes_.push_back(std::make_unique<ModbusAxis>(rig_.axis(r), link_));
}

ModbusAxis& Gantry::axis(AxisRole role) {
  for (auto& a : axes_)
    if (a->config().role == role) return *a;
  throw base::ConfigError(std::string("no ") + to_string(role) + " axis");
}

std::vector<ModbusAxis*> Gantry::axes() {
  std::vector<ModbusAxis*> out;
  for (auto& a : axes_) out.push_back(a.get());
  return out;
}

void Gantry::connect() {
  Busy busy(busy_);
  link_->connect();
  for (auto& a : axes_) {
    a->sync();
    estopped_ = estopped_ || a->state() == AxisState::estopped;  // latched in the drive
  }
  // An e-stop here (perhaps while the link was down, or during this connect): into the drives
  // that do not hold it yet, and onto every axis.
  if (estopped_)
    for (auto& a : axes_) a->quick_stop();
}

void Gantry::wait_all(const std::vector<ModbusAxis*>& moving) {
  std::vector<bool> done(moving.size(), false);
  for (;;) {
    bool all = true;
    for (std::size_t k = 0; k < moving.size(); ++k) {
      if (done[k]) continue;
      try {
        done[k] = moving[k]->poll();
      } catch (const std::exception&) {
        for (auto* other : moving)
          if (other != moving[k] && other->state() == AxisState::moving) {
            try {
              other->stop();
            } catch (const std::exception& e) {  // the first fault is the one thrown; this one is told
              base::logger("motion")->error("stopping {} after {}'s fault failed too: {}", other->name(),
                                            moving[k]->name(), e.what());
            }
          }
        throw;
      }
      all = all && done[k];
    }
    if (all) return;
    if (estopped_) {
      for (auto* a : moving) a->quick_stop();  // mark them; the drives have it already
      throw AxisFault("e-stop during the move");
    }
    std::this_thread::sleep_for(kPollInterval);
  }
}

void Gantry::home() {
  if (estopped_) throw AxisFault("the gantry is e-stopped: clear it first");
  Busy busy(busy_);
  // All refused, before any axis starts, if one would home towards a pressed limit switch.
  for (auto& a : axes_)
    if (auto why = a->why_towards_switch(a->config().home_position); !why.empty())
      throw AxisFault("homing refused: " + why);
  for (auto& a : axes_) a->home();
  wait_all(axes());
}

std::string Gantry::why_unsafe(const Joints& t) const {
  if (estopped_) return "the gantry is e-stopped: clear it first";
  for (const auto& a : axes_)
    if (auto why = a->why_not_ready(); !why.empty()) return a->name() + ": " + why;
  for (const auto& a : axes_)
    if (auto why = a->why_towards_switch(t[a->config().role]); !why.empty()) return why;
  return drivers::why_unsafe(rig_, kinematics_, t);
}

void Gantry::move_to(const Joints& target) {
  Busy busy(busy_);
  if (auto why = why_unsafe(target); !why.empty()) throw AxisFault("move refused: " + why);
  std::vector<ModbusAxis*> moving;
  for (auto& a : axes_) {
    try {
      a->start_move(target[a->config().role]);
    } catch (const std::exception&) {
      for (auto* m : moving) m->stop();
      throw;
    }
    moving.push_back(a.get());
  }
  wait_all(moving);
}

void Gantry::move_to_view(const Eigen::Vector3d& camera, const Eigen::Vector3d& light) {
  const auto j = kinematics_.inverse(camera, light, position());
  if (auto* why = std::get_if<std::string>(&j)) throw AxisFault("unreachable: " + *why);
  move_to(std::get<Joints>(j));
}

Joints Gantry::position() {
  Joints j;
  for (auto& a : axes_) j[a->config().role] = a->read().position;
  return j;
}

void Gantry::estop() {
  estopped_ = true;
  for (auto& a : axes_) a->halt();  // the drives latch it
  // Idle: mark the axes now. Busy: the moving thread marks them when it sees the latch.
  if (!busy_)
    for (auto& a : axes_) a->quick_stop();
}

void Gantry::clear() {
  for (auto& a : axes_) a->clear();
  estopped_ = false;
}

double Gantry::move_time(const Joints& from, const Joints& to) const {
  double t = 0.0;
  for (const auto& a : axes_) {
    const AxisRole r = a->config().role;
    t = std::max(t, trapezoid_time(to[r] - from[r], a->config().max_velocity, a->config().max_acceleration));
  }
  return t;
}

}  // namespace gonio::drivers
