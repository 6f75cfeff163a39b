// The planner as a whole: the one-pixel object of section 5, determinism, coverage, and the
// comparison with the baselines.

#include <cmath>
#include <optional>
#include <vector>

#include <gtest/gtest.h>

#include "../test_support.h"
#include "gonio/planner/plan.h"
#include "gonio/planner/search.h"

namespace gonio::planner {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

std::shared_ptr<ElevationLimits> everywhere() {
  return std::make_shared<ElevationLimits>(-90 * kDeg, 90 * kDeg, 5 * kDeg);
}

class OnePixel : public ::testing::TestWithParam<std::tuple<Refinement, CovarianceNorm>> {};

TEST_P(OnePixel, ReachesFullRankInFourViewsThenShrinksEveryView) {
  EvaluatorOptions eo;
  eo.uncertainty.norm = std::get<1>(GetParam());
  eo.threads = 1;
  auto ev = make_cpu_evaluator(one_pixel_surface(std::make_shared<LafortuneModel>(), kPaperBeta), eo);
  SearchOptions so;
  so.distance = 2.0;
  so.refinement = std::get<0>(GetParam());
  so.seed = 5;
  auto planner = make_strategy(Strategy::planner, so, std::make_shared<ElevationLimits>(0.0, 90 * kDeg, 5 * kDeg));
  double previous = INFINITY;
  for (int view = 1; view <= 14; ++view) {
    const auto next = planner->next(*ev);
    ASSERT_TRUE(next.has_value()) << "view " << view;
    ev->commit(next->view);
    const int rank = ev->field().rank(0);
    EXPECT_EQ(rank, std::min(view, 4)) << "view " << view;
    const double norm = ev->field().covariance_norm(0, eo.uncertainty.norm);
    if (view > 4) {
      EXPECT_LT(norm, previous) << "view " << view;
    }
    previous = norm;
  }
}

INSTANTIATE_TEST_SUITE_P(RefinementsAndNorms, OnePixel,
                         ::testing::Combine(::testing::Values(Refinement::nelder_mead, Refinement::powell,
                                                              Refinement::none),
                                            ::testing::Values(CovarianceNorm::two, CovarianceNorm::frobenius)));

std::vector<ViewRecord> plan(const PreparedObject& o, const std::string& strategy, int views, std::uint64_t seed,
                             std::shared_ptr<ElevationLimits> reach = everywhere()) {
  auto ev = make_cpu_evaluator(o.surface, {});
  SearchOptions so;
  so.views = views;
  so.seed = seed;
  auto s = make_strategy(base::parse_enum<Strategy>(strategy), so, std::move(reach));
  return plan_views(*ev, *s, views);
}

PreparedObject duck(int resolution) {
  return prepare_object(test::kDuck, {.resolution = resolution}, std::make_shared<LafortuneModel>(), kPaperBeta);
}

TEST(Planner, IsDeterministicForASeed) {
  const PreparedObject o = duck(48);
  const auto a = plan(o, "planner", 4, 3), b = plan(o, "planner", 4, 3), c = plan(o, "planner", 4, 4);
  ASSERT_EQ(a.size(), 4u);
  ASSERT_EQ(b.size(), 4u);
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].view.camera, b[i].view.camera);
    EXPECT_EQ(a[i].view.light, b[i].view.light);
    EXPECT_EQ(a[i].gain, b[i].gain);
    EXPECT_EQ(a[i].evaluations, b[i].evaluations);
  }
  EXPECT_NE(a[0].view.camera, c[0].view.camera);
}

TEST(Planner, RefinementOnlyImprovesTheDiscreteChoice) {
  const PreparedObject o = duck(48);
  for (auto refinement : {Refinement::nelder_mead, Refinement::powell}) {
    auto coarse_ev = make_cpu_evaluator(o.surface, {});
    auto fine_ev = make_cpu_evaluator(o.surface, {});
    SearchOptions coarse, fine;
    coarse.refinement = Refinement::none;
    fine.refinement = refinement;
    auto p0 = make_strategy(Strategy::planner, coarse, everywhere());
    auto p1 = make_strategy(Strategy::planner, fine, everywhere());
    for (int view = 0; view < 3; ++view) {
      const auto a = p0->next(*coarse_ev);
      const auto b = p1->next(*fine_ev);
      ASSERT_TRUE(a && b);
      EXPECT_GE(b->gain, a->gain);
      EXPECT_GT(b->evaluations, a->evaluations);
      EXPECT_LE(b->evaluations, a->evaluations + 100u);  // the refinement budget
      // Keep both on the same state.
      coarse_ev->commit(b->view);
      fine_ev->commit(b->view);
    }
  }
}

TEST(Planner, KeepsToTheReachableSet) {
  const PreparedObject o = duck(48);
  auto reach = std::make_shared<ElevationLimits>(0.0, 45 * kDeg, 20 * kDeg);
  for (const std::string strategy : {"planner", "random", "uniform", "front"}) {
    for (const auto& r : plan(o, strategy, 5, 9, reach)) {
      EXPECT_EQ(reach->why_unreachable(r.view), "") << strategy;
      EXPECT_NEAR(r.view.camera.norm(), 3.0, 1e-9) << strategy;
      EXPECT_NEAR(r.view.light.norm(), 3.0, 1e-9) << strategy;
    }
  }
  EXPECT_NE(reach->why_unreachable({{3, 0, -0.5}, {0, 3, 0.5}}).find("camera elevation"), std::string::npos);
  EXPECT_NE(reach->why_unreachable({{3, 0, 0.5}, {3, 0.1, 0.5}}).find("apart"), std::string::npos);
}

TEST(Planner, StopsWhenNothingGainsEnough) {
  const PreparedObject o = duck(32);
  auto ev = make_cpu_evaluator(o.surface, {});
  SearchOptions so;
  so.stop_gain = 1e300;
  auto planner = make_strategy(Strategy::planner, so, everywhere());
  EXPECT_TRUE(plan_views(*ev, *planner, 5).empty());
}

TEST(Planner, SeesNearlyAllTheObservableSurfaceInTenViews) {
  const PreparedObject o = duck(128);
  // Observable: lit from some position and seen from some (other) position of a dense set.
  const double cos_max = std::cos(80 * kDeg);
  geometry::TexelBits observable(geometry::texel_words(o.atlas.texels.size()), 0), bits;
  for (const auto& d : fibonacci_sphere(400)) {
    o.surface.visibility->reachable_from(3.0 * d, cos_max, bits);
    for (std::size_t w = 0; w < bits.size(); ++w) observable[w] |= bits[w];
  }
  std::size_t count = 0;
  for (auto w : observable) count += std::popcount(w);
  const double observable_fraction = double(count) / o.atlas.texels.size();
  EXPECT_GT(observable_fraction, 0.97);
  const auto views = plan(o, "planner", 10, 1);
  ASSERT_EQ(views.size(), 10u);
  EXPECT_GE(views.back().metrics.seen_fraction / observable_fraction, 0.99);
}

TEST(Planner, BeatsEveryBaselineAfterTwentyViews) {
  const PreparedObject o = duck(128);
  const auto planned = plan(o, "planner", 20, 1).back().metrics;
  for (const std::string baseline : {"random", "uniform", "front"}) {
    const auto b = plan(o, baseline, 20, 1).back().metrics;
    EXPECT_GT(planned.mean_rank, b.mean_rank) << baseline;
    EXPECT_LT(planned.median_log10_cov, b.median_log10_cov) << baseline;
    RecordProperty(baseline + "_mean_rank", std::to_string(b.mean_rank));
  }
  RecordProperty("planner_mean_rank", std::to_string(planned.mean_rank));
}

// Views with camera and light both above the horizon take 1 s, others 1000 s; each call's
// starting view is kept.
class UpperHalfIsQuick final : public MotionTime {
 public:
  double seconds(const View* from, const View& to) const override {
    froms.push_back(from ? std::optional<View>(*from) : std::nullopt);
    return to.camera.z() > 0 && to.light.z() > 0 ? 1.0 : 1000.0;
  }
  mutable std::vector<std::optional<View>> froms;
};

TEST(Planner, WeighsTheTimeToTakeAView) {
  const PreparedObject o = duck(32);
  auto motion = std::make_shared<UpperHalfIsQuick>();
  auto ev = make_cpu_evaluator(o.surface, {});
  auto weighed = make_strategy(Strategy::planner, {}, everywhere(), motion);
  auto plain = make_strategy(Strategy::planner, {}, everywhere());
  int plain_lower = 0;
  View last;
  for (int view = 0; view < 4; ++view) {
    motion->froms.clear();
    const auto a = weighed->next(*ev);
    const auto b = plain->next(*ev);
    ASSERT_TRUE(a && b);
    EXPECT_GT(a->view.camera.z(), 0) << "view " << view;
    EXPECT_GT(a->view.light.z(), 0) << "view " << view;
    EXPECT_EQ(a->gain, ev->evaluate(a->view)) << "the gain reported is the view's gain, not per second";
    plain_lower += !(b->view.camera.z() > 0 && b->view.light.z() > 0);
    // Every candidate is timed from where the rig stands: nowhere yet, then the view before.
    ASSERT_FALSE(motion->froms.empty());
    for (const auto& f : motion->froms) {
      ASSERT_EQ(f.has_value(), view > 0);
      if (f) {
        EXPECT_EQ(f->camera, last.camera);
      }
    }
    last = a->view;
    ev->commit(a->view);
  }
  EXPECT_GT(plain_lower, 0) << "by gain alone some view lies below the horizon (else this shows nothing)";
}

// From where it stood, a resumed planner plans what an uninterrupted one does.
class DistanceTakesTime final : public MotionTime {
 public:
  double seconds(const View* from, const View& to) const override {
    return 0.1 + (from ? (from->camera - to.camera).norm() + (from->light - to.light).norm() : 0.0);
  }
};

TEST(Planner, WeighingMotionResumesWhereTheRigStood) {
  const PreparedObject o = duck(32);
  auto motion = std::make_shared<DistanceTakesTime>();
  SearchOptions so;
  so.refine_evaluations = 30;
  auto whole = make_strategy(Strategy::planner, so, everywhere(), motion);
  auto ev = make_cpu_evaluator(o.surface, {});
  std::vector<View> views;
  for (const auto& r : plan_views(*ev, *whole, 3)) views.push_back(r.view);
  ASSERT_EQ(views.size(), 3u);
  auto resumed_ev = make_cpu_evaluator(o.surface, {});
  resumed_ev->commit(views[0]);
  resumed_ev->commit(views[1]);
  auto resumed = make_strategy(Strategy::planner, so, everywhere(), motion);
  resumed->seek(2);
  resumed->arms_at(&views[1]);
  const auto third = resumed->next(*resumed_ev);
  ASSERT_TRUE(third);
  EXPECT_EQ(third->view.camera, views[2].camera);
  EXPECT_EQ(third->view.light, views[2].light);
  // Standing elsewhere, it would plan another.
  auto elsewhere = make_strategy(Strategy::planner, so, everywhere(), motion);
  elsewhere->seek(2);
  const View far{-views[1].camera, -views[1].light};
  elsewhere->arms_at(&far);
  EXPECT_NE(elsewhere->next(*resumed_ev)->view.camera, views[2].camera);
}

}  // namespace
}  // namespace gonio::planner
