#include "gonio/sim/in_process.h"

#include "gonio/sim/virtual_devices.h"

namespace gonio::sim {

InProcessSim::InProcessSim(drivers::RigConfig rig, SimConfig sim, double time_scale)
    : rig_(std::move(rig)), sim_(std::move(sim)) {
  if (time_scale > 0) sim_.time_scale = time_scale;
  server_ = std::make_shared<SimServer>(rig_, SimOptions{0, sim_.time_scale, "", sim_.following_error});
  devices_ = std::make_shared<rig::DeviceRegistry>();
  add_virtual_devices(*devices_, sim_, server_);
  server_->start();
  rig_.connection.host = "127.0.0.1";
  rig_.connection.device.clear();
  rig_.connection.port = server_->port();
}

InProcessSim::InProcessSim(const std::filesystem::path& rig_file, double time_scale)
    : InProcessSim(drivers::RigConfig::load(rig_file), SimConfig::load(rig_file), time_scale) {}

// Stops serving; a camera still open keeps the stopped server (what it asks of it) alive.
InProcessSim::~InProcessSim() {
  server_->stop();
}

}  // namespace gonio::sim
