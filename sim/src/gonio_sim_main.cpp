// gonio-sim: serves the simulated gantry of a rig configuration over Modbus TCP on loopback, and
// with --gige its camera over GigE Vision. Prints "gonio-sim: listening on 127.0.0.1:PORT" once
// it accepts connections (and the camera serves).
#include <sys/resource.h>

#include <algorithm>
#include <csignal>
#include <iostream>
#include <memory>

#include <CLI/CLI.hpp>

#include "gonio/sim/sim_server.h"
#include "gonio/sim/simulated_camera.h"

namespace {
gonio::sim::SimServer* g_server = nullptr;
void on_signal(int) {
  if (g_server) g_server->stop();
}

// Descriptors for max_connections clients and a few of its own: the soft limit raised as far
// as the hard one allows (often 1024 by default, below what a flood of clients needs).
void allow_descriptors(int max_connections) {
  rlimit r{};
  if (getrlimit(RLIMIT_NOFILE, &r) != 0) return;
  const rlim_t want = static_cast<rlim_t>(max_connections) + 64;
  if (r.rlim_cur >= want) return;
  r.rlim_cur = r.rlim_max == RLIM_INFINITY ? want : std::min(want, r.rlim_max);
  if (setrlimit(RLIMIT_NOFILE, &r) != 0 || r.rlim_cur < want)
    std::cerr << "gonio-sim: warning: " << r.rlim_cur << " descriptors allowed, fewer than --max-connections "
              << max_connections << " needs: connections beyond them wait until others close\n";
}
}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"gonio-sim: a simulated BRDF gantry as a Modbus TCP server"};
  std::string config = "config/sim.toml";
  gonio::sim::SimOptions o;
  double time_scale = 0;
  app.add_option("--config", config, "rig configuration (TOML)")->capture_default_str();
  app.add_option("--port", o.port, "TCP port on 127.0.0.1 (0: pick a free one)")->capture_default_str();
  app.add_option("--time-scale", time_scale,
                 "simulated seconds per second (default: the configuration's [sim] time_scale)");
  app.add_option("--target-log", o.target_log, "append every target received to this file");
  app.add_option("--max-connections", o.max_connections, "clients served at once; more are closed on arrival")
      ->capture_default_str()
      ->check(CLI::Range(1, 65536));
  app.add_option("--idle-timeout", o.idle_timeout, "seconds a silent connection stays open")
      ->capture_default_str()
      ->check(CLI::Range(0.001, 1e6));
  app.add_option("--request-timeout", o.request_timeout, "seconds a client may take to complete a request it began")
      ->capture_default_str()
      ->check(CLI::Range(0.001, 1e6));
  std::string gige;
  app.add_option("--gige", gige,
                 "also serve the camera at the gantry's pose over GigE Vision on loopback, as Aravis-Fake-SERIAL")
      ->type_name("SERIAL");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    const auto rig = gonio::drivers::RigConfig::load(config);
    const auto sim = gonio::sim::SimConfig::load(config);
    o.time_scale = time_scale > 0 ? time_scale : sim.time_scale;
    o.following_error = sim.following_error;
    allow_descriptors(o.max_connections);
    gonio::sim::SimServer server(rig, o);
    std::unique_ptr<gonio::sim::SimulatedCamera> camera;
    if (!gige.empty()) camera = std::make_unique<gonio::sim::SimulatedCamera>(server, rig, sim, gige);
    g_server = &server;
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    std::cout << "gonio-sim: listening on 127.0.0.1:" << server.port() << std::endl;
    if (camera) std::cout << "gonio-sim: camera " << camera->aravis_id() << " on GigE Vision (loopback)" << std::endl;
    server.run();
  } catch (const std::exception& e) {
    std::cerr << "gonio-sim: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
