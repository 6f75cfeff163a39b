#pragma once
// The simulated rig inside another process (goniod --sim, the tests): gonio-sim's Modbus server
// on an ephemeral loopback port, serving until destroyed, a device registry with its virtual devices, and
// the rig configuration pointed at it — so everything else runs the real drivers on it.

#include <memory>

#include "gonio/device/rig_config.h"
#include "gonio/rig/device_registry.h"
#include "gonio/sim/sim_config.h"
#include "gonio/sim/sim_server.h"

namespace gonio::sim {

class InProcessSim {
 public:
  // time_scale: simulated seconds per wall-clock second (0: sim's).
  InProcessSim(drivers::RigConfig rig, SimConfig sim, double time_scale = 0.0);
  // A rig file's rig and its [sim] table.
  explicit InProcessSim(const std::filesystem::path& rig_file, double time_scale = 0.0);
  ~InProcessSim();
  InProcessSim(const InProcessSim&) = delete;
  InProcessSim& operator=(const InProcessSim&) = delete;

  // The configuration with its connection on the server's port.
  const drivers::RigConfig& rig() const { return rig_; }
  const SimConfig& sim() const { return sim_; }
  SimServer& server() { return *server_; }
  // The real drivers and the simulator's: what a Rig of rig() opens its devices through.
  std::shared_ptr<const rig::DeviceRegistry> devices() const { return devices_; }

 private:
  drivers::RigConfig rig_;
  SimConfig sim_;
  std::shared_ptr<SimServer> server_;
  std::shared_ptr<rig::DeviceRegistry> devices_;
};

}  // namespace gonio::sim
