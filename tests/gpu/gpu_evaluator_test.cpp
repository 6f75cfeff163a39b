// The GPU evaluator against the CPU one. Skipped (not failed) where no GL context can be made.

#include "gonio/gpu/gpu_evaluator.h"

#include <algorithm>
#include <cmath>

#include <gtest/gtest.h>

#include "../test_support.h"
#include "gonio/gpu/context.h"
#include "gonio/planner/plan.h"
#include "gonio/planner/search.h"
#include "gpu_test_support.h"

namespace gonio::gpu {
namespace {

namespace gp = gonio::planner;
constexpr double kDeg = std::numbers::pi / 180.0;

// The GPU evaluator shadow-maps the mesh; the CPU one, compared with it here, does the same (by
// default the CPU casts rays, which moves the duck's gains by 0.3 % in the median).
gp::PreparedObject object(const std::string& mesh, int resolution) {
  return gp::prepare_object(mesh, {.resolution = resolution}, std::make_shared<gp::LafortuneModel>(), gp::kPaperBeta,
                            gp::VisibilityMethod::depth_maps);
}

std::shared_ptr<gp::ElevationLimits> everywhere() {
  return std::make_shared<gp::ElevationLimits>(-90 * kDeg, 90 * kDeg, 5 * kDeg);
}

std::vector<gp::View> candidates(int n, std::uint64_t seed) {
  std::vector<gp::View> out;
  const auto d = gp::fibonacci_sphere(n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      if (i != j && (i * 31 + j * 17 + seed) % 3 == 0) out.push_back({3.0 * d[i], 3.0 * d[j]});
  return out;
}

void commit_uniform(gp::Evaluator& a, gp::Evaluator& b, int views) {
  gp::SearchOptions so;
  so.views = views;
  auto s = gp::make_strategy(gp::Strategy::uniform, so, everywhere());
  for (int v = 0; v < views; ++v) {
    const auto next = s->next(a);
    a.commit(next->view);
    b.commit(next->view);
  }
}

struct Comparison {
  int candidates = 0, within = 0;
  double worst = 0.0, median = 0.0;
};

Comparison compare(gp::Evaluator& cpu, gp::Evaluator& gpu, const std::vector<gp::View>& views) {
  std::vector<double> a(views.size()), b(views.size());
  cpu.evaluate(views, a);
  gpu.evaluate(views, b);
  Comparison c;
  std::vector<double> rel;
  for (std::size_t k = 0; k < views.size(); ++k) {
    if (a[k] == 0.0 && b[k] == 0.0) continue;
    const double r = std::abs(a[k] - b[k]) / std::max(std::abs(a[k]), std::abs(b[k]));
    rel.push_back(r);
    c.within += r <= 1e-3;
    c.worst = std::max(c.worst, r);
  }
  c.candidates = static_cast<int>(rel.size());
  if (!rel.empty()) {
    std::nth_element(rel.begin(), rel.begin() + rel.size() / 2, rel.end());
    c.median = rel[rel.size() / 2];
  }
  return c;
}

TEST(GpuEvaluator, MatchesTheCpuOnTheSphere) {
  SKIP_WITHOUT_GPU();
  const auto o = object("sphere", 64);
  auto cpu = gp::make_cpu_evaluator(o.surface, {});
  auto gpu = make_gpu_evaluator(o.surface, {});
  EXPECT_NE(gpu->name().find("gpu ("), std::string::npos);
  for (int warm : {0, 3, 6}) {
    if (warm) commit_uniform(*cpu, *gpu, 3);
    const Comparison c = compare(*cpu, *gpu, candidates(24, warm));
    EXPECT_GT(c.candidates, 100);
    EXPECT_EQ(c.within, c.candidates) << "worst " << c.worst << " after " << warm << " views";
  }
}

TEST(GpuEvaluator, RebasedMatchesTheCpuRebased) {
  SKIP_WITHOUT_GPU();
  const auto o = object("sphere", 64);
  auto cpu = gp::make_cpu_evaluator(o.surface, {});
  auto gpu = make_gpu_evaluator(o.surface, {});
  commit_uniform(*cpu, *gpu, 3);
  std::vector<gp::View> committed;
  const auto d = gp::fibonacci_sphere(3);
  for (int k = 0; k < 3; ++k) committed.push_back({3.0 * d[k], 3.0 * d[(k + 1) % 3]});
  std::vector<double> beta(o.surface.texels.size() * 4);
  for (std::size_t i = 0; i < o.surface.texels.size(); ++i) {
    const double z = o.surface.texels[i].position.z();
    const double b[4] = {0.25 + 0.1 * z, -0.9, 0.9, 30 + 15 * z};
    std::copy(b, b + 4, &beta[4 * i]);
  }
  cpu->rebase(beta, committed);
  gpu->rebase(beta, committed);
  const Comparison c = compare(*cpu, *gpu, candidates(24, 3));
  EXPECT_GT(c.candidates, 100);
  EXPECT_EQ(c.within, c.candidates) << "worst " << c.worst;
}

TEST(GpuEvaluator, MatchesTheCpuOnTheDuck) {
  SKIP_WITHOUT_GPU();
  const auto o = object(gonio::test::kDuck, 128);
  auto cpu = gp::make_cpu_evaluator(o.surface, {});
  auto gpu = make_gpu_evaluator(o.surface, {});
  for (int warm : {0, 4, 8}) {
    if (warm) commit_uniform(*cpu, *gpu, 4);
    const Comparison c = compare(*cpu, *gpu, candidates(30, warm));
    // Both shadow-map the mesh, but rasterise it differently: where a texel's visibility flips
    // at a silhouette, a candidate's gain moves by that texel's share.
    EXPECT_GT(c.candidates, 200);
    EXPECT_GE(c.within, 0.95 * c.candidates) << "after " << warm << " views";
    EXPECT_LT(c.median, 1e-5) << "after " << warm << " views";
    RecordProperty("median_rel_after_" + std::to_string(warm), std::to_string(c.median));
    RecordProperty("worst_rel_after_" + std::to_string(warm), std::to_string(c.worst));
    std::printf("duck after %d views: %d candidates, %d within 1e-3, median %.2e, worst %.2e\n", warm, c.candidates,
                c.within, c.median, c.worst);
  }
}

TEST(GpuEvaluator, PlansTheSameViewsAsTheCpu) {
  SKIP_WITHOUT_GPU();
  const auto o = object("sphere", 48);
  auto cpu = gp::make_cpu_evaluator(o.surface, {});
  auto gpu = make_gpu_evaluator(o.surface, {});
  gp::SearchOptions so;
  so.seed = 11;
  auto pc = gp::make_strategy(gp::Strategy::planner, so, everywhere());
  auto pg = gp::make_strategy(gp::Strategy::planner, so, everywhere());
  const auto a = gp::plan_views(*cpu, *pc, 10);
  const auto b = gp::plan_views(*gpu, *pg, 10);
  ASSERT_EQ(a.size(), 10u);
  ASSERT_EQ(b.size(), 10u);
  for (std::size_t v = 0; v < a.size(); ++v) {
    EXPECT_LT((a[v].view.camera - b[v].view.camera).norm(), 1e-6) << "view " << v + 1;
    EXPECT_LT((a[v].view.light - b[v].view.light).norm(), 1e-6) << "view " << v + 1;
    EXPECT_NEAR(a[v].gain, b[v].gain, 1e-3 * a[v].gain) << "view " << v + 1;
    EXPECT_EQ(a[v].metrics.rank_fraction, b[v].metrics.rank_fraction) << "view " << v + 1;
  }
}

TEST(GpuEvaluator, OnePixelObjectReachesFullRankInFourViews) {
  SKIP_WITHOUT_GPU();
  gp::EvaluatorOptions eo;
  auto gpu = make_gpu_evaluator(gp::one_pixel_surface(std::make_shared<gp::LafortuneModel>(), gp::kPaperBeta), eo);
  gp::SearchOptions so;
  so.distance = 2.0;
  auto planner =
      gp::make_strategy(gp::Strategy::planner, so, std::make_shared<gp::ElevationLimits>(0.0, 90 * kDeg, 5 * kDeg));
  for (int view = 1; view <= 6; ++view) {
    const auto next = planner->next(*gpu);
    ASSERT_TRUE(next);
    gpu->commit(next->view);
    EXPECT_EQ(gpu->field().rank(0), std::min(view, 4));
  }
}

TEST(GpuEvaluator, KeepsTheCpusAccuracyOnIllConditionedPoints) {
  SKIP_WITHOUT_GPU();
  // The one-pixel object after many views holds a full-rank H graded over many orders; every
  // candidate's gain then rests on its smallest eigenvalues.
  const auto surface = gp::one_pixel_surface(std::make_shared<gp::LafortuneModel>(), gp::kPaperBeta);
  auto cpu = gp::make_cpu_evaluator(surface, {});
  auto gpu = make_gpu_evaluator(surface, {});
  gp::SearchOptions so;
  so.distance = 2.0;
  auto planner =
      gp::make_strategy(gp::Strategy::planner, so, std::make_shared<gp::ElevationLimits>(0.0, 90 * kDeg, 5 * kDeg));
  for (int v = 0; v < 12; ++v) {
    const auto next = planner->next(*cpu);
    cpu->commit(next->view);
    gpu->commit(next->view);
  }
  const double* lambda = cpu->field().eigenvalues(0);
  EXPECT_GT(lambda[3] / lambda[0], 1e4);
  std::vector<gp::View> views;
  for (const auto& c : gp::fibonacci_sphere(60))
    for (const auto& l : gp::fibonacci_sphere(13))
      if (c.z() > 0.2 && l.z() > 0.2) views.push_back({2.0 * c, 2.0 * l});
  std::vector<double> a(views.size()), b(views.size());
  cpu->evaluate(views, a);
  gpu->evaluate(views, b);
  int positive = 0;
  for (std::size_t k = 0; k < views.size(); ++k) {
    EXPECT_NEAR(a[k], b[k], 1e-9 * std::abs(a[k]) + 1e-300) << k;
    positive += a[k] > 0;
  }
  EXPECT_GT(positive, 100);
}

TEST(GpuEvaluator, AutoSaysWhichItUsed) {
  SKIP_WITHOUT_GPU();
  const auto o = object("sphere", 32);
  std::string note;
  auto cpu = make_evaluator(gp::EvaluatorKind::cpu, o.surface, {}, &note);
  EXPECT_EQ(note, "cpu");
  auto any = make_evaluator(gp::EvaluatorKind::automatic, o.surface, {}, &note);
  EXPECT_TRUE(note.rfind("gpu (", 0) == 0 || note.rfind("cpu (no GPU: ", 0) == 0) << note;
  // auto leaves a software rasteriser alone: the CPU evaluator is faster than llvmpipe.
  if (GlContext::create()->software()) {
    EXPECT_TRUE(note.rfind("cpu (no GPU: only a software rasteriser", 0) == 0) << note;
  }
  auto forced = make_evaluator(gp::EvaluatorKind::gpu, o.surface, {}, &note);
  EXPECT_TRUE(note.rfind("gpu (", 0) == 0) << note;
  gp::EvaluatorOptions homogeneous;
  homogeneous.objective = gp::Objective::homogeneous;
  auto fallback = make_evaluator(gp::EvaluatorKind::automatic, o.surface, homogeneous, &note);
  EXPECT_TRUE(note.rfind("cpu (no GPU: ", 0) == 0) << note;
  try {
    base::parse_enum<gp::EvaluatorKind>("quantum");
    FAIL() << "parsed an evaluator of no kind";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "must be cpu, gpu or auto, not 'quantum'");
  }
}

}  // namespace
}  // namespace gonio::gpu
