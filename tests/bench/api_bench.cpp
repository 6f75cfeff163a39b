// goniod's API under load, in process on the simulated rig (docs/benchmarks.md, "The API"):
//   BM_Status       GET /v1/status on one kept-alive connection (each reads the four axes over
//                   Modbus from gonio-sim);
//   BM_ScanList     GET /v1/scans (the journal only);
//   BM_ScanFollowed a 6-view scan's wall time with 0 and with 20 event-stream clients following.
#include <benchmark/benchmark.h>

#include <atomic>
#include <thread>

#include "gonio/api/client.h"
#include "gonio/api/event_bus.h"
#include "gonio/api/server.h"
#include "gonio/daemon/scan_engine.h"
#include "gonio/sim/in_process.h"

namespace {

namespace ga = gonio::api;
namespace gdm = gonio::daemon;
namespace fs = std::filesystem;

const std::string kToken(40, 't');

struct Daemon {
  fs::path dir;
  gonio::sim::InProcessSim sim{GONIO_SOURCE_DIR "/config/sim.toml", 40.0};
  ga::EventBus bus;
  std::unique_ptr<gdm::ScanEngine> engine;
  std::unique_ptr<ga::ApiServer> server;
  Daemon() {
    dir = fs::temp_directory_path() / ("gonio-api-bench-" + std::to_string(::getpid()));
    fs::remove_all(dir);
    gdm::EngineOptions o;
    o.state_dir = dir;
    ga::publish_engine_events(bus, o);
    engine =
        std::make_unique<gdm::ScanEngine>(std::make_unique<gonio::rig::Rig>(sim.rig(), sim.devices()), std::move(o));
    ga::ServerOptions s;
    s.config.port = 0;
    s.tokens = {ga::legacy_token(kToken)};
    server = std::make_unique<ga::ApiServer>(*engine, bus, s);
  }
  ~Daemon() {
    server.reset();
    engine.reset();
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
  ga::Endpoint endpoint() const {
    ga::Endpoint e;
    e.port = server->port();
    e.token = kToken;
    return e;
  }
};

void BM_Status(benchmark::State& state) {
  Daemon d;
  ga::Client c(d.endpoint());
  for (auto _ : state)
    if (c.get("/v1/status").status != 200) state.SkipWithError("status failed");
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_Status)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_ScanList(benchmark::State& state) {
  Daemon d;
  ga::Client c(d.endpoint());
  for (int k = 0; k < 10; ++k) c.post("/v1/scans", "[object]\nmesh = \"torus\"\nradius_mm = 120\n", "application/toml");
  for (auto _ : state)
    if (c.get("/v1/scans").status != 200) state.SkipWithError("list failed");
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ScanList)->Unit(benchmark::kMicrosecond)->UseRealTime();

// A scan's wall time, from start to completed, with `followers` event-stream clients reading.
void BM_ScanFollowed(benchmark::State& state) {
  const int followers = static_cast<int>(state.range(0));
  for (auto _ : state) {
    Daemon d;
    ga::Client c(d.endpoint());
    const std::string id =
        c.post("/v1/scans",
               "[object]\nmesh = \"torus\"\nradius_mm = 120\n[planner]\natlas = 48\nsphere_points = 16\n"
               "refine_evaluations = 12\n[budget]\nviews = 6\n",
               "application/toml")
            .json()["id"];
    std::atomic<int> views{0};
    std::vector<std::unique_ptr<ga::Client>> clients;
    std::vector<std::thread> threads;
    std::atomic<int> connected{0};
    for (int k = 0; k < followers; ++k) {
      clients.push_back(std::make_unique<ga::Client>(d.endpoint()));
      threads.emplace_back([&, k] {
        clients[k]->follow("", [&](const ga::SseEvent& e) {
          if (e.type == "snapshot") ++connected;
          if (e.type == "view") ++views;
          return !(e.type == "scan" && e.data.find("\"completed\"") != std::string::npos);
        });
      });
    }
    while (connected < followers) std::this_thread::yield();  // every stream is open
    const auto t0 = std::chrono::steady_clock::now();
    c.post("/v1/scans/" + id + "/start");
    for (auto& t : threads) t.join();
    if (followers == 0) d.engine->wait_idle();
    state.SetIterationTime(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    state.counters["views_seen"] = views.load();
  }
}
BENCHMARK(BM_ScanFollowed)->Arg(0)->Arg(20)->Iterations(1)->UseManualTime()->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
