#pragma once
// gonio-sim's camera over real GigE Vision on loopback: the virtual camera (scene, then sensor
// model) at the simulated gantry's pose as it is when a frame is triggered, lit by the simulated
// lamp as it is then. Clients open it through Aravis as Aravis-Fake-<serial>.

#include <memory>
#include <string>

#include "gonio/device/rig_config.h"
#include "gonio/sim/sim_config.h"
#include "gonio/sim/sim_server.h"

namespace gonio::sim {

class SimulatedCamera {
 public:
  // Serves until destroyed; `server` must outlive it. Throws std::runtime_error.
  SimulatedCamera(SimServer& server, const drivers::RigConfig& rig, const SimConfig& sim, const std::string& serial);
  ~SimulatedCamera();
  SimulatedCamera(const SimulatedCamera&) = delete;
  SimulatedCamera& operator=(const SimulatedCamera&) = delete;

  std::string aravis_id() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gonio::sim
