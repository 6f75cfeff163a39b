#pragma once
// The simulated rig inside another process (goniod --sim, the tests): gonio-sim's Modbus server
// on an ephemeral loopback port, serving until destroyed, its virtual devices registered, and
// the rig configuration pointed at it — so everything else runs the real drivers on it.

#include <memory>

#include "gonio/drivers/rig_config.h"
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

 private:
  drivers::RigConfig rig_;
  SimConfig sim_;
  std::unique_ptr<SimServer> server_;
};

}  // namespace gonio::sim
