// goniod: the scan daemon. Runs the scans in its state directory's journal (resuming any that
// were running when it stopped) and serves its API (daemon/api/); with --run, one scan to its
// end, printing each view, and the API on its Unix socket alone.
#include <csignal>
#include <cstdio>
#include <iostream>
#include <mutex>
#include <thread>

#include <pthread.h>

#include <CLI/CLI.hpp>

#include "gonio/api/event_bus.h"
#include "gonio/api/server.h"
#include "gonio/api/service.h"
#include "gonio/base/log.h"
#include "gonio/daemon/daemon_config.h"
#include "gonio/daemon/reconstruction.h"
#include "gonio/daemon/scan_engine.h"
#include "gonio/sim/in_process.h"

namespace {

namespace gdm = gonio::daemon;

void print_view(const gdm::ViewReport& r) {
  std::string ranks;
  for (double f : r.metrics.rank_fraction) {
    char b[16];
    std::snprintf(b, sizeof b, "%5.1f ", 100.0 * f);
    ranks += b;
  }
  std::printf("%4d/%-3d (%5.2f %5.2f %5.2f)  (%5.2f %5.2f %5.2f)  %6.2f  %6.2f  %7.2f  %6.2f  %s %6.1f  %7.0f\n",
              r.index + 1, r.total, r.view.camera.x(), r.view.camera.y(), r.view.camera.z(), r.view.light.x(),
              r.view.light.y(), r.view.light.z(), r.plan_seconds, r.move_seconds, r.capture_seconds,
              r.planner_wait_seconds, ranks.c_str(), 100.0 * r.metrics.seen_fraction, r.eta_seconds);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"goniod: runs planned reflectance scans on a BRDF gantry"};
  std::string config_path, rig_path, state_dir, run_path, log_level;
  bool sim = false, once = false;
  double time_scale = 0.0;
  int api_port = -1;
  app.add_option("--config", config_path, "daemon configuration (TOML; see config/goniod.toml)");
  app.add_flag("--sim", sim, "the simulated gantry, lamp and camera in process (gonio-sim's, on loopback)");
  app.add_option("--rig", rig_path, "rig configuration, overriding the daemon configuration's");
  int fit_atlas = 512;
  app.add_option("--fit-atlas", fit_atlas, "reconstruction atlas of the fit after each view (0: no fit)")
      ->capture_default_str();
  app.add_option("--state-dir", state_dir, "state directory (journal, frames); default: the user's state dir");
  app.add_option("--run", run_path, "run this scan (TOML) to its end, print each view, and exit");
  app.add_flag("--once", once, "exit once no scan is queued or running");
  app.add_option("--time-scale", time_scale, "--sim: simulated seconds per second (default: the rig file's)");
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error, critical or off");
  app.add_option("--api-port", api_port,
                 "serve the API over TCP on this port, overriding [api] port (0: any free port; with --run too)")
      ->check(CLI::Range(0, 65535));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }

  // Signals are taken by sigwait on this thread alone: block them before any thread starts.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGUSR1);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  // A client that goes away mid-reply is the API's error to handle, not a signal that ends goniod.
  std::signal(SIGPIPE, SIG_IGN);

  try {
    gdm::DaemonConfig config = config_path.empty() ? gdm::DaemonConfig{} : gdm::DaemonConfig::load(config_path);
    gonio::base::set_log_level(log_level.empty() ? config.log_level : log_level);
    auto log = gonio::base::logger("goniod");
    if (!rig_path.empty()) config.rig = rig_path;
    if (config.rig.empty()) {
      if (!sim)
        throw std::invalid_argument("no rig file: give --rig or rig = \"...\" in the daemon configuration (or --sim)");
      config.rig = GONIO_DEFAULT_SIM_RIG;
    }
    gonio::drivers::RigConfig rig = gonio::drivers::RigConfig::load(config.rig);
    std::optional<gdm::ScanSpec> spec;
    if (!run_path.empty()) spec = gdm::ScanSpec::load(run_path);

    std::unique_ptr<gonio::sim::InProcessSim> simulated;
    if (sim) {
      gonio::sim::SimConfig simulator = gonio::sim::SimConfig::load(config.rig);
      if (spec) {  // the simulator puts the scan's object on its turntable
        simulator.scene.mesh = spec->object.mesh;
        simulator.scene.up = spec->object.up;
        simulator.scene.turn = spec->object.turn;
        simulator.scene.offset = spec->object.offset;
        if (const double r = gonio::geometry::load_object(spec->object).radius; r > 0) simulator.scene.radius = r;
      }
      simulated = std::make_unique<gonio::sim::InProcessSim>(rig, simulator,
                                                             time_scale > 0 ? time_scale : config.sim_time_scale);
      rig = simulated->rig();
      log->info("simulated gantry on 127.0.0.1:{}", rig.connection.port);
    }
    std::filesystem::path dir = !state_dir.empty() ? std::filesystem::path(state_dir) : config.state_dir;
    if (dir.empty()) dir = gdm::default_state_dir() / (sim ? "sim" : "");

    gdm::EngineOptions options;
    options.state_dir = dir;
    options.evaluator = config.evaluator;
    if (fit_atlas > 0) {
      gdm::ReconstructionOptions fit;
      fit.atlas = fit_atlas;
      options.processor = gdm::make_fit_processor(dir, fit);
    }
    std::string watched;       // the --run scan: written here, below, once the engine may already run it
    std::mutex watched_mutex;  // so on_view, on the engine's processing thread, reads it under this
    options.on_view = [&](const gdm::ViewReport& r) {
      std::lock_guard lock(watched_mutex);
      if (r.scan == watched) print_view(r);
    };
    gonio::api::EventBus bus(static_cast<std::size_t>(config.api.event_window));  // outlives the engine that feeds it
    gonio::api::publish_engine_events(bus, options);
    auto devices = simulated ? simulated->devices() : std::make_shared<const gonio::rig::DeviceRegistry>();
    gdm::ScanEngine engine(std::make_unique<gonio::rig::Rig>(rig, std::move(devices)), options);
    log->info("state directory {}", dir.string());

    gonio::api::ServerOptions api;
    api.config = config.api;
    if (api_port >= 0) api.config.port = api_port;
    api.tcp = !spec || api_port >= 0;  // --run serves the socket alone unless asked: runs side by side
    api.socket = !config.api.socket.empty() ? config.api.socket : gonio::api::default_socket(dir);
    api.fit_atlas = fit_atlas;
    api.uploads = dir / "uploads";
    api.tls_cert = config.api.tls_cert;
    api.tls_key = config.api.tls_key;
    std::string tokens;
    if (api.tcp) api.tokens = gonio::api::configured_tokens(config.api, dir, tokens);
    gonio::api::ApiServer server(engine, bus, api);
    if (api.tcp)
      std::printf("goniod: API on %s://%s:%d (%s) and %s\n", api.tls_cert.empty() ? "http" : "https",
                  api.config.bind.c_str(), server.port(), tokens.c_str(), api.socket.c_str());
    else
      std::printf("goniod: API on %s\n", api.socket.c_str());
    std::fflush(stdout);
    // Ready once the engine and the API serve and the rig's state is known (asked again every
    // 2 s until it answers); the watchdog pings while the journal answers and a running scan
    // makes progress.
    const std::chrono::duration<double> stall(config.watchdog_stall_s);
    gonio::api::ServiceNotifier service([&] { return engine.why_unhealthy(stall); },
                                        [&] { return engine.storage_fault(); });
    service.ready_when([&] { return engine.why_rig_unknown(); }, std::chrono::seconds(2));

    if (spec) {
      // The same scan left unfinished here (goniod stopped or killed) goes on; otherwise a new one.
      const auto earlier = engine.unfinished(spec->text);
      {
        const std::string id = earlier ? *earlier : engine.create(spec->text, run_path);
        std::lock_guard lock(watched_mutex);
        watched = id;
      }
      const gdm::ScanInfo found = engine.info(watched);
      if (found.state == gdm::ScanState::created || found.state == gdm::ScanState::validated) {
        const gdm::Validation v = engine.validate(watched);
        if (!v.ok()) {
          for (const auto& p : v.problems) std::cerr << "goniod: " << run_path << ": " << p << "\n";
          return 2;
        }
        std::printf("goniod: scan %s of %s (%d views), predicted %.0f s (motion %.0f s, exposures %.1f s)\n",
                    watched.c_str(), spec->object.mesh.c_str(), spec->budget.views, v.predicted_seconds,
                    v.motion_seconds, v.exposure_seconds);
        engine.start(watched);
      } else {
        std::printf("goniod: scan %s of %s goes on after %d of %d views (%s%s%s)\n", watched.c_str(),
                    spec->object.mesh.c_str(), found.views_done, found.views_total, gdm::to_string(found.state),
                    found.message.empty() ? "" : ": ", found.message.c_str());
        if (found.state == gdm::ScanState::paused) engine.resume(watched);
      }
      std::printf(
          "view     camera               light                  plan s  move s  capture  wait s  "
          "rank 0/1/2/3/4 %%                seen %%   ETA s\n");
      std::fflush(stdout);
      once = true;
    }
    std::thread idle_watch;
    if (once)
      idle_watch = std::thread([&] {
        engine.wait_idle();
        kill(getpid(), SIGUSR1);
      });
    int sig = 0;
    sigwait(&signals, &sig);
    if (sig != SIGUSR1) log->info("signal {}: stopping", sig);
    service.stopping();
    engine.stop();  // a scan still running is left queued, resumed at the next start
    server.stop();  // after the engine: event streams see its last states
    int code = 0;
    if (!watched.empty()) {
      const gdm::ScanInfo i = engine.info(watched);
      std::printf("goniod: scan %s %s after %d views%s%s\n", watched.c_str(), gdm::to_string(i.state), i.views_done,
                  i.message.empty() ? "" : ": ", i.message.c_str());
      code = i.state == gdm::ScanState::completed ? 0 : 1;
    }
    if (idle_watch.joinable()) idle_watch.join();
    return code;
  } catch (const std::exception& e) {
    std::cerr << "goniod: error: " << e.what() << "\n";
    return 1;
  }
}
