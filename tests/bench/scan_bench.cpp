// A whole simulated scan through the engine (gonio-sim in process, real Modbus TCP, the virtual
// camera and lamp), 20 planned views of the simulator's torus at real time scale:
//   build/tests/bench/scan_bench [--benchmark_filter=BM_Scan/1] [time scale as the benchmark arg]
// Prints each view (plan, move, capture and the time the gantry waited for the planner) and
// reports, as counters, the means and `wait_fraction`: the gantry's wait after view 1 over the
// scan's time after view 1 (target <= 5 % whenever planning is faster than move + capture).

#include <benchmark/benchmark.h>

#include <unistd.h>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <mutex>

#include "gonio/daemon/scan_engine.h"
#include "gonio/sim/in_process.h"

namespace gdm = gonio::daemon;

namespace {

const char* kSpec = R"([object]
mesh = "torus"
radius_mm = 120
[planner]
seed = 3
[budget]
views = 20
)";

void BM_Scan(benchmark::State& state) {
  const double time_scale = static_cast<double>(state.range(0));
  for (auto _ : state) {
    const auto dir = std::filesystem::temp_directory_path() / ("gonio-scan-bench-" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir);
    gonio::sim::InProcessSim sim(GONIO_SOURCE_DIR "/config/sim.toml", time_scale);
    std::mutex m;
    std::vector<gdm::ViewReport> views;
    gdm::EngineOptions options;
    options.state_dir = dir;
    options.on_view = [&](const gdm::ViewReport& r) {
      std::lock_guard lock(m);
      views.push_back(r);
      std::printf("view %2d/%d  plan %5.2f s  move %5.2f s  capture %5.2f s  waited %5.2f s\n", r.index + 1, r.total,
                  r.plan_seconds, r.move_seconds, r.capture_seconds, r.planner_wait_seconds);
      std::fflush(stdout);
    };
    gdm::ScanEngine engine(std::make_unique<gonio::rig::Rig>(sim.rig(), sim.devices()), options);
    const std::string id = engine.create(kSpec, "scan_bench");
    const auto started = std::chrono::steady_clock::now();
    engine.start(id);
    engine.wait_idle();
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    const gdm::ScanInfo info = engine.info(id);
    if (info.state != gdm::ScanState::completed) state.SkipWithError(("scan " + info.message).c_str());
    double plan = 0, move = 0, capture = 0, wait_after_first = 0, after_first = 0;
    for (const auto& v : views) {
      plan += v.plan_seconds;
      move += v.move_seconds;
      capture += v.capture_seconds;
      if (v.index > 0) {
        wait_after_first += v.planner_wait_seconds;
        after_first += v.planner_wait_seconds + v.move_seconds + v.capture_seconds;
      }
    }
    const double n = std::max<std::size_t>(1, views.size());
    state.counters["views"] = static_cast<double>(views.size());
    state.counters["scan_s"] = total;
    state.counters["plan_s"] = plan / n;
    state.counters["move_s"] = move / n;
    state.counters["capture_s"] = capture / n;
    state.counters["wait_after_first_s"] = wait_after_first;
    state.counters["wait_fraction"] = after_first > 0 ? wait_after_first / after_first : 0.0;
    std::filesystem::remove_all(dir);
  }
}
BENCHMARK(BM_Scan)->Arg(1)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
