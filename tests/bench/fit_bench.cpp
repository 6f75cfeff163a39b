// Resampling and fitting cost per view at the reconstruction atlas's resolution:
//   build/tests/bench/fit_bench [--benchmark_filter=BM_Fit/1024]
// Scans the simulator's torus (12 planned views, gonio-sim in process at 40x time scale) once a
// material — config/sim.toml's (0), and config/materials/three-lobe.toml (1), whose clusters take
// three lobes — then for each atlas resolution resamples every view from its files and refits
// after each, warm, as goniod does. Counters: resample_s and fit_s (mean per view), fitted
// texels, clusters and the most lobes a cluster has.

#include <benchmark/benchmark.h>

#include <unistd.h>
#include <chrono>
#include <filesystem>
#include <map>

#include "gonio/daemon/reconstruction.h"
#include "gonio/daemon/scan_engine.h"
#include "gonio/sim/in_process.h"
#include "gonio/sim/material_config.h"

namespace gdm = gonio::daemon;
namespace fs = std::filesystem;

namespace {

const char* kSpec = R"([object]
mesh = "torus"
radius_mm = 120
[planner]
feedback = false
[budget]
views = 12
)";

// The scan's folder for a material (0: the rig file's; 1: three lobes), made once.
fs::path scan(int material) {
  const fs::path state =
      fs::temp_directory_path() / ("gonio-fit-bench-" + std::to_string(::getpid()) + "-" + std::to_string(material));
  fs::remove_all(state);
  const fs::path rig_file = GONIO_SOURCE_DIR "/config/sim.toml";
  auto sim_config = gonio::sim::SimConfig::load(rig_file);
  if (material == 1)
    sim_config.scene.material = gonio::sim::material_from_spec(GONIO_SOURCE_DIR "/config/materials/three-lobe.toml");
  gonio::sim::InProcessSim sim(gonio::drivers::RigConfig::load(rig_file), std::move(sim_config), 40.0);
  gdm::EngineOptions o;
  o.state_dir = state;
  gdm::ScanEngine engine(std::make_unique<gonio::rig::Rig>(sim.rig(), sim.devices()), std::move(o));
  const std::string id = engine.create(kSpec);
  engine.start(id);
  engine.wait_idle();
  return state / "scans" / id;
}

const fs::path& scanned(int material) {
  static std::map<int, fs::path> made;
  auto it = made.find(material);
  if (it == made.end()) it = made.emplace(material, scan(material)).first;
  return it->second;
}

double since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

void BM_Fit(benchmark::State& state) {
  const fs::path& dir = scanned(static_cast<int>(state.range(1)));
  gdm::ReconstructionOptions o;
  o.atlas = static_cast<int>(state.range(0));
  for (auto _ : state) {
    fs::remove_all(dir / "fit");
    gdm::Reconstruction r(gdm::ScanSpec::load(dir / "scan.toml"), dir, o);
    double resample = 0, fit = 0;
    for (int v = 0; v < 12; ++v) {
      auto t = std::chrono::steady_clock::now();
      r.add_view(v);
      resample += since(t);
      t = std::chrono::steady_clock::now();
      r.refit();
      fit += since(t);
    }
    state.counters["resample_s"] = resample / 12;
    state.counters["fit_s"] = fit / 12;
    state.counters["texels"] = static_cast<double>(r.fit().texels());
    state.counters["fitted"] = static_cast<double>(r.fit().fitted());
    state.counters["clusters"] = static_cast<double>(r.fit().clusters.size());
    state.counters["lobes"] = static_cast<double>(r.fit().max_lobes());
  }
}
BENCHMARK(BM_Fit)->ArgsProduct({{512, 1024}, {0, 1}})->Iterations(1)->Unit(benchmark::kSecond);

}  // namespace

BENCHMARK_MAIN();
