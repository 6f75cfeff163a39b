// Planner benchmarks: one candidate evaluation, one position's visibility and one planned view
// at several atlas resolutions, on the bundled duck after a few committed views (a realistic
// mix of ranks).
//
//   build/tests/bench/planner_bench [--benchmark_filter=...]

#include <benchmark/benchmark.h>

#include <memory>

#include "gonio/planner/brdf.h"
#include "gonio/planner/plan.h"
#include "gonio/planner/search.h"

namespace gp = gonio::planner;

namespace {

const char* kDuck = GONIO_TEST_DATA_DIR "/duck.obj";

struct Setup {
  gp::PreparedObject object;
  std::unique_ptr<gp::Evaluator> evaluator;
  std::shared_ptr<const gp::ElevationLimits> reach;
};

Setup make_setup(int resolution, int warm_views) {
  Setup s;
  gonio::geometry::AtlasOptions atlas;
  atlas.resolution = resolution;
  s.object = gp::prepare_object(kDuck, atlas, std::make_shared<gp::LafortuneModel>(), gp::kPaperBeta);
  s.evaluator = gp::make_cpu_evaluator(s.object.surface, {});
  s.reach = std::make_shared<gp::ElevationLimits>(-1.5707963, 1.5707963, 5.0 * 3.14159265 / 180);
  // Commit views of the uniform baseline so that the points hold ranks 0 ... 4.
  gp::SearchOptions so;
  so.views = warm_views;
  auto uniform = gp::make_strategy(gp::Strategy::uniform, so, s.reach);
  gp::plan_views(*s.evaluator, *uniform, warm_views);
  return s;
}

std::vector<gp::View> candidate_pairs(int positions) {
  std::vector<gp::View> views;
  const auto dirs = gp::fibonacci_sphere(positions);
  for (int i = 0; i < positions; ++i)
    for (int j = 0; j < positions; ++j)
      if (i != j && dirs[i].dot(dirs[j]) < 0.99) views.push_back({3.0 * dirs[i], 3.0 * dirs[j]});
  return views;
}

// Time per candidate with visibility cached (as in the discrete search). Arguments: atlas
// resolution, views committed before (the cost must not grow with them).
void BM_CandidateEvaluation(benchmark::State& state) {
  Setup s = make_setup(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  const auto views = candidate_pairs(24);
  std::vector<double> gains(views.size());
  s.evaluator->evaluate(views, gains);  // fills the visibility cache
  for (auto _ : state) {
    s.evaluator->evaluate(views, gains);
    benchmark::DoNotOptimize(gains.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(views.size()));
  state.counters["texels"] = static_cast<double>(s.object.atlas.texels.size());
  // Seconds per candidate (printed with an SI prefix: 800u = 0.8 ms).
  state.counters["per_candidate"] = benchmark::Counter(
      static_cast<double>(views.size()), benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_CandidateEvaluation)
    ->Args({128, 2})
    ->Args({128, 30})
    ->Args({512, 8})
    ->Args({1024, 8})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// A candidate at two positions never seen before: visibility of both plus the evaluation (as
// in the refinement).
void BM_FreshCandidate(benchmark::State& state) {
  Setup s = make_setup(static_cast<int>(state.range(0)), 8);
  int k = 0;
  for (auto _ : state) {
    const double a = 0.001 * ++k;
    const gp::View v{3.0 * gp::direction(a, 0.3), 3.0 * gp::direction(a + 1.0, 0.6)};
    benchmark::DoNotOptimize(s.evaluator->evaluate(v));
  }
}
BENCHMARK(BM_FreshCandidate)->Arg(128)->Arg(512)->Arg(1024)->Unit(benchmark::kMillisecond)->UseRealTime();

// One planned view: discrete search over 48 positions (2256 pairs) plus Nelder-Mead.
void BM_PlannedView(benchmark::State& state) {
  Setup s = make_setup(static_cast<int>(state.range(0)), 8);
  gp::SearchOptions so;
  auto planner = gp::make_strategy(gp::Strategy::planner, so, s.reach);
  std::size_t evaluations = 0;
  for (auto _ : state) {
    const auto v = planner->next(*s.evaluator);
    evaluations += v ? v->evaluations : 0;
  }
  state.counters["evaluations"] =
      benchmark::Counter(static_cast<double>(evaluations), benchmark::Counter::kAvgIterations);
}
BENCHMARK(BM_PlannedView)->Arg(128)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
