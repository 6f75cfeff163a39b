// Candidate evaluation on the GPU and on the CPU side by side, on the bundled duck after 8
// committed views, and one planned view on the GPU.
//
//   build/tests/bench/gpu_bench [--benchmark_filter=...]

#include <benchmark/benchmark.h>

#include <cstdio>
#include <memory>

#include "gonio/gpu/context.h"
#include "gonio/gpu/gpu_evaluator.h"
#include "gonio/planner/brdf.h"
#include "gonio/planner/plan.h"
#include "gonio/planner/search.h"

namespace gp = gonio::planner;

namespace {

const char* kDuck = GONIO_TEST_DATA_DIR "/duck.obj";

std::unique_ptr<gp::Evaluator> make(const gp::PreparedObject& o, bool gpu) {
  return gpu ? gonio::gpu::make_gpu_evaluator(o.surface, {}) : gp::make_cpu_evaluator(o.surface, {});
}

void warm_up(gp::Evaluator& ev, int views) {
  gp::SearchOptions so;
  so.views = views;
  auto uniform = gp::make_strategy(gp::Strategy::uniform, so,
                                   std::make_shared<gp::ElevationLimits>(-1.5707963, 1.5707963, 0.0873));
  gp::plan_views(ev, *uniform, views);
}

// Arguments: atlas resolution, 1 = GPU / 0 = CPU. 2256 pairs of 48 positions, reach cached.
void BM_Candidates(benchmark::State& state) {
  gonio::geometry::AtlasOptions atlas;
  atlas.resolution = static_cast<int>(state.range(0));
  const auto o = gp::prepare_object(kDuck, atlas, std::make_shared<gp::LafortuneModel>(), gp::kPaperBeta);
  std::unique_ptr<gp::Evaluator> ev;
  try {
    ev = make(o, state.range(1) != 0);
  } catch (const gonio::gpu::GpuError& e) {
    state.SkipWithError(e.what());
    return;
  }
  warm_up(*ev, 8);
  std::vector<gp::View> views;
  const auto d = gp::fibonacci_sphere(48);
  for (int i = 0; i < 48; ++i)
    for (int j = 0; j < 48; ++j)
      if (i != j) views.push_back({3.0 * d[i], 3.0 * d[j]});
  std::vector<double> gains(views.size());
  ev->evaluate(views, gains);
  for (auto _ : state) {
    ev->evaluate(views, gains);
    benchmark::DoNotOptimize(gains.data());
  }
  state.SetLabel(ev->name());
  state.counters["per_candidate"] = benchmark::Counter(
      static_cast<double>(views.size()), benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_Candidates)
    ->ArgsProduct({{128, 512, 1024}, {0, 1}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(1.0);

// One planned view on the GPU: 2256 pairs + 100 Nelder-Mead evaluations.
void BM_PlannedViewGpu(benchmark::State& state) {
  gonio::geometry::AtlasOptions atlas;
  atlas.resolution = static_cast<int>(state.range(0));
  const auto o = gp::prepare_object(kDuck, atlas, std::make_shared<gp::LafortuneModel>(), gp::kPaperBeta);
  std::unique_ptr<gp::Evaluator> ev;
  try {
    ev = make(o, true);
  } catch (const gonio::gpu::GpuError& e) {
    state.SkipWithError(e.what());
    return;
  }
  warm_up(*ev, 8);
  auto planner = gp::make_strategy(gp::Strategy::planner, {},
                                   std::make_shared<gp::ElevationLimits>(-1.5707963, 1.5707963, 0.0873));
  for (auto _ : state) benchmark::DoNotOptimize(planner->next(*ev));
}
BENCHMARK(BM_PlannedViewGpu)->Arg(128)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);

}  // namespace

BENCHMARK_MAIN();
