#include "gonio/sim/in_process.h"

#include "gonio/sim/devices.h"

namespace gonio::sim {

InProcessSim::InProcessSim(drivers::RigConfig rig, SimConfig sim, double time_scale)
    : rig_(std::move(rig)), sim_(std::move(sim)) {
  if (time_scale > 0) sim_.time_scale = time_scale;
  server_ = std::make_unique<SimServer>(rig_, SimOptions{0, sim_.time_scale, "", sim_.following_error});
  register_devices(sim_, server_.get());
  server_->start();
  rig_.connection.host = "127.0.0.1";
  rig_.connection.device.clear();
  rig_.connection.port = server_->port();
}

InProcessSim::InProcessSim(const std::filesystem::path& rig_file, double time_scale)
    : InProcessSim(drivers::RigConfig::load(rig_file), SimConfig::load(rig_file), time_scale) {}

InProcessSim::~InProcessSim() {
  register_devices(sim_);
}  // no camera left asking a server that is gone

}  // namespace gonio::sim
