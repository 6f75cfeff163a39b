// Motion over Modbus TCP on loopback against gonio-sim (in process):
//   build/tests/bench/motion_bench
// BM_RoundTrip: one axis read (one request). BM_ViewToView: moves between two views at real
// speed (time scale 1); `overhead_ms` is the wall time beyond the trapezoid estimate, per view.

#include <benchmark/benchmark.h>

#include <chrono>
#include <numbers>

#include "gonio/motion/gantry.h"
#include "gonio/sim/sim_server.h"

namespace gd = gonio::drivers;

namespace {

struct Bench {
  gd::RigConfig rig = gd::RigConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  std::unique_ptr<gonio::sim::SimServer> server;
  std::unique_ptr<gd::Gantry> gantry;
  explicit Bench(double time_scale) {
    server = std::make_unique<gonio::sim::SimServer>(rig, gonio::sim::SimOptions{0, time_scale, ""});
    server->start();
    rig.connection.port = server->port();
    gantry = std::make_unique<gd::Gantry>(rig);
    gantry->connect();
    gantry->home();
  }
};

void BM_RoundTrip(benchmark::State& state) {
  Bench b(1.0);
  auto& axis = b.gantry->axis(gd::AxisRole::turntable);
  for (auto _ : state) benchmark::DoNotOptimize(axis.read());
}
BENCHMARK(BM_RoundTrip)->Unit(benchmark::kMicrosecond);

void BM_ViewToView(benchmark::State& state) {
  Bench b(1.0);
  gd::Gantry& g = *b.gantry;
  constexpr double kDeg = std::numbers::pi / 180.0;
  gd::Joints a = g.position(), c = a;
  // Every axis moves: 4 deg on the turntable and the light's turn, 3 deg on the arms.
  c.turntable += 4 * kDeg;
  c.light_azimuth += 4 * kDeg;
  c.camera_elevation += 3 * kDeg;
  c.light_elevation += 3 * kDeg;
  const double physical = g.move_time(a, c);
  double overhead = 0.0;
  int moves = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    g.move_to(moves % 2 ? a : c);
    overhead += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() - physical;
    ++moves;
  }
  state.counters["physical_ms"] = physical * 1e3;
  state.counters["overhead_ms"] = overhead * 1e3 / moves;
}
BENCHMARK(BM_ViewToView)->Unit(benchmark::kMillisecond)->Iterations(10)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
