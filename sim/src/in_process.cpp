#include "gonio/sim/in_process.h"

#include "gonio/sim/devices.h"

namespace gonio::sim {

InProcessSim::InProcessSim(drivers::RigConfig rig, double time_scale) : rig_(std::move(rig)) {
  register_devices();
  server_ = std::make_unique<SimServer>(rig_, SimOptions{0, time_scale > 0 ? time_scale : rig_.time_scale, ""});
  server_->start();
  rig_.connection.host = "127.0.0.1";
  rig_.connection.device.clear();
  rig_.connection.port = server_->port();
}

InProcessSim::~InProcessSim() { server_->stop(); }

}  // namespace gonio::sim
