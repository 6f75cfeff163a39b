#pragma once
// The gantry: its four axes, kinematics and safety. Every target is checked against the soft
// limits and the arms' separation before anything goes on the wire; nothing moves before all
// axes are homed; an e-stop halts every axis and latches until cleared; the axes of a view move
// together and the view counts as reached only when all have arrived.

#include <array>
#include <atomic>
#include <memory>
#include <string>
#include <vector>

#include "gonio/motion/kinematics.h"
#include "gonio/motion/modbus_axis.h"

namespace gonio::drivers {

class Gantry {
 public:
  explicit Gantry(RigConfig rig);

  const RigConfig& rig() const { return rig_; }
  const GantryKinematics& kinematics() const { return kinematics_; }
  ModbusAxis& axis(AxisRole role);
  std::vector<ModbusAxis*> axes();
  ModbusLink& link() { return *link_; }
  // The link, for other devices on the rig's bus (a Modbus lamp).
  std::shared_ptr<ModbusLink> shared_link() const { return link_; }

  // Connects and takes over each drive's state (see ModbusAxis::sync). Throws LinkError or
  // AxisFault (a drive already in fault).
  void connect();
  // Homes every axis (together) and waits until all are homed. Throws AxisFault; with nothing
  // sent where an axis would home towards a pressed limit switch.
  void home();
  // Why these joints may not be commanded (empty: they may): the e-stop, then each axis's
  // state (ModbusAxis::why_not_ready), then motion towards a pressed limit switch
  // (ModbusAxis::why_towards_switch), then the soft limits and separation (safety.h).
  std::string why_unsafe(const Joints& target) const;
  // Moves all axes to `target` together and returns once all are in position; refuses unsafe
  // targets with nothing sent. On any axis fault the others are stopped and AxisFault thrown.
  void move_to(const Joints& target);
  // The same for a camera and a light position in the object frame (metres).
  void move_to_view(const Eigen::Vector3d& camera, const Eigen::Vector3d& light);
  Joints position();
  // Halts every axis and latches until clear(). The one call that may come from another thread
  // while the gantry moves, homes or connects: the move in progress then ends with AxisFault;
  // a connect in progress passes the latch on to every axis. It never waits out a reconnect's
  // back-off (ModbusLink::write_urgent).
  void estop();
  bool estopped() const { return estopped_; }
  void clear();
  // Seconds a move from `from` to `to` takes: axes concurrent, each a trapezoid.
  double move_time(const Joints& from, const Joints& to) const;

 private:
  void wait_all(const std::vector<ModbusAxis*>& moving);

  RigConfig rig_;
  GantryKinematics kinematics_;
  std::shared_ptr<ModbusLink> link_;
  std::vector<std::unique_ptr<ModbusAxis>> axes_;
  std::atomic<bool> estopped_{false};
  std::atomic<bool> busy_{false};  // a move or homing is in progress on the owner's thread
};

}  // namespace gonio::drivers
