#include "gonio/sim/in_process.h"

#include "gonio/sim/devices.h"

namespace gonio::sim {

InProcessSim::InProcessSim(drivers::RigConfig rig, double time_scale) : rig_(std::move(rig)) {
  server_ = std::make_unique<SimServer>(rig_, SimOptions{0, time_scale > 0 ? time_scale : rig_.time_scale, ""});
  register_devices(server_.get());
  server_->start();
  rig_.connection.host = "127.0.0.1";
  rig_.connection.device.clear();
  rig_.connection.port = server_->port();
}

InProcessSim::~InProcessSim() { register_devices(); }  // no camera left asking a server that is gone

}  // namespace gonio::sim
