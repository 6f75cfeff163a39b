#include "gonio/planner/evaluator.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <gtest/gtest.h>

#include "../test_support.h"
#include "gonio/planner/plan.h"
#include "gonio/planner/search.h"

namespace gonio::planner {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

PreparedObject duck(int resolution) {
  return prepare_object(test::kDuck, {.resolution = resolution}, std::make_shared<LafortuneModel>(), kPaperBeta);
}

std::vector<View> candidates(int n, double distance = 3.0) {
  std::vector<View> out;
  const auto d = fibonacci_sphere(n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      if (i != j) out.push_back({distance * d[i], distance * d[j]});
  return out;
}

// Commits a few views so that points hold a mix of ranks.
void warm_up(Evaluator& ev, int views) {
  SearchOptions so;
  so.views = views;
  auto uniform = make_strategy(
      Strategy::uniform, so, std::make_shared<ElevationLimits>(-std::numbers::pi / 2, std::numbers::pi / 2, 5 * kDeg));
  plan_views(ev, *uniform, views);
}

double total_uncertainty(const UncertaintyField& f) {
  double s = 0.0;
  for (std::size_t i = 0; i < f.size(); ++i) s += f.uncertainty(i);
  return s;
}

TEST(CpuEvaluator, GainsDoNotDependOnThreadsOrBatching) {
  const PreparedObject o = duck(64);
  EvaluatorOptions one, two;
  one.threads = 1;
  two.threads = 2;
  auto a = make_cpu_evaluator(o.surface, one);
  auto b = make_cpu_evaluator(o.surface, two);
  warm_up(*a, 6);
  warm_up(*b, 6);
  const auto views = candidates(12);
  std::vector<double> ga(views.size()), gb(views.size());
  a->evaluate(views, ga);
  b->evaluate(views, gb);
  int positive = 0;
  for (std::size_t k = 0; k < views.size(); ++k) {
    EXPECT_EQ(ga[k], gb[k]) << k;
    EXPECT_EQ(b->evaluate(views[k]), gb[k]) << k;  // one at a time
    positive += ga[k] > 0;
  }
  EXPECT_GT(positive, static_cast<int>(views.size()) / 2);
  EXPECT_EQ(a->evaluations(), views.size() + 6);
}

// A batch is evaluated in groups (of at most 4096 views over 128 positions): however it is
// split, each view's gain is the one it has alone.
TEST(CpuEvaluator, BigBatchesGiveEachViewItsOwnGain) {
  const PreparedObject o = duck(48);
  auto ev = make_cpu_evaluator(o.surface, {});
  warm_up(*ev, 4);
  std::vector<View> views = candidates(70);  // 4,830 pairs of 70 positions
  const auto d = fibonacci_sphere(300);
  for (int i = 0; i + 1 < 300; i += 2) views.push_back({3.0 * d[i], 3.0 * d[i + 1]});  // 300 more positions
  std::vector<double> gains(views.size());
  ev->evaluate(views, gains);
  int positive = 0;
  for (std::size_t k = 0; k < views.size(); k += 7) {
    EXPECT_EQ(gains[k], ev->evaluate(views[k])) << k;
    positive += gains[k] > 0;
  }
  for (std::size_t k = views.size() - 150; k < views.size(); ++k) EXPECT_EQ(gains[k], ev->evaluate(views[k])) << k;
  EXPECT_GT(positive, 300);
}

TEST(CpuEvaluator, GainIsTheDropOfTheTotalUncertainty) {
  const PreparedObject o = duck(64);
  auto ev = make_cpu_evaluator(o.surface, {});
  for (const View& v : {View{{3, 0, 0.5}, {2.5, 1.5, 0.5}}, View{{0, 0, 3}, {0.5, -0.5, 2.9}},
                        View{{-2, 2, 0.7}, {-2.6, 1, 1.1}}, View{{0.3, -2.9, 0}, {-1.2, -2.7, -0.5}}}) {
    const double before = total_uncertainty(ev->field());
    const double gain = ev->evaluate(v);
    ev->commit(v);
    const double after = total_uncertainty(ev->field());
    EXPECT_GT(gain, 0.0);
    EXPECT_NEAR(before - after, gain, 1e-9 * gain);
  }
}

// A rig that cannot put the light 40-50 degrees from the camera: the uniform baseline's own
// placement (45 degrees). It turns the light around the camera instead of giving up.
TEST(Baselines, UniformTurnsTheLightWhereTheRigCannotReachIt) {
  class NotNear45 final : public Reachability {
   public:
    std::string why_unreachable(const View& v) const override {
      const double a = std::acos(std::clamp(v.camera.normalized().dot(v.light.normalized()), -1.0, 1.0));
      return std::abs(a - 45 * kDeg) < 5 * kDeg ? "the light collides with the camera arm" : "";
    }
    double min_elevation() const override { return -std::numbers::pi / 2; }
    double max_elevation() const override { return std::numbers::pi / 2; }
  };
  const PreparedObject o = duck(32);
  auto ev = make_cpu_evaluator(o.surface, {});
  SearchOptions so;
  so.views = 6;
  const auto reach = std::make_shared<NotNear45>();
  auto uniform = make_strategy(Strategy::uniform, so, reach);
  for (int k = 0; k < 6; ++k) {
    const auto p = uniform->next(*ev);
    ASSERT_TRUE(p.has_value()) << "view " << k;
    EXPECT_EQ(reach->why_unreachable(p->view), "") << "view " << k;
    ev->commit(p->view);
  }
}

TEST(CpuEvaluator, NothingIsGainedWhereCameraMeetsLight) {
  const PreparedObject o = duck(64);
  auto ev = make_cpu_evaluator(o.surface, {});  // minimum separation 5 degrees
  const Eigen::Vector3d cam = 3.0 * direction(0.2, 0.3);
  EXPECT_EQ(ev->evaluate({cam, 3.0 * direction(0.2 + 4.0 * kDeg, 0.3)}), 0.0);
  EXPECT_GT(ev->evaluate({cam, 3.0 * direction(0.2 + 6.0 * kDeg, 0.3)}), 0.0);
}

TEST(CpuEvaluator, NarrowFieldOfViewSeesLess) {
  const PreparedObject o = duck(64);
  EvaluatorOptions narrow;
  narrow.camera_fov = 8.0 * kDeg;
  auto wide = make_cpu_evaluator(o.surface, {});
  auto tight = make_cpu_evaluator(o.surface, narrow);
  const View v{{3, 0, 0.3}, {2.6, 1.4, 0.4}};
  wide->commit(v);
  tight->commit(v);
  const double seen_wide = summarise(wide->field()).seen_fraction;
  const double seen_tight = summarise(tight->field()).seen_fraction;
  EXPECT_GT(seen_wide, 0.1);
  EXPECT_GT(seen_tight, 0.0);
  EXPECT_LT(seen_tight, 0.25 * seen_wide);
}

TEST(CpuEvaluator, HomogeneousObjectiveShrinksWithRepetition) {
  const PreparedObject o = duck(64);
  EvaluatorOptions h;
  h.objective = Objective::homogeneous;
  auto ev = make_cpu_evaluator(o.surface, h);
  const View v{{3, 0, 0.3}, {2.6, 1.4, 0.4}};
  const double first = ev->evaluate(v);
  ev->commit(v);
  const double again = ev->evaluate(v);
  EXPECT_GT(first, 1e9);  // one view raises the rank of the summed H: a rank gain
  EXPECT_GT(again, 0.0);
  EXPECT_LT(again, first);
}

TEST(CpuEvaluator, HomogeneousStateTakesEveryCommittedView) {
  // A view with camera and light together gains nothing, but once taken its samples count.
  const PreparedObject o = duck(64);
  EvaluatorOptions h;
  h.objective = Objective::homogeneous;
  auto ev = make_cpu_evaluator(o.surface, h);
  const View together{{3, 0, 0.3}, {3, 0.05, 0.3}};
  const View other{{0.3, 3, 0.4}, {-1.2, 2.7, 0.6}};
  EXPECT_EQ(ev->evaluate(together), 0.0);
  const double before = ev->evaluate(other);
  ev->commit(together);
  EXPECT_GT(summarise(ev->field()).seen_fraction, 0.1);
  EXPECT_LT(ev->evaluate(other), before);
}

// A refit's new parameters: the state rebuilt from the committed views at them is the state a
// fresh evaluator at those parameters reaches committing the same views, bit for bit.
TEST(CpuEvaluator, RebaseEqualsAFreshEvaluatorAtTheNewParameters) {
  const PreparedObject o = duck(48);
  auto ev = make_cpu_evaluator(o.surface, {});
  const auto views = candidates(5);
  std::vector<View> committed(views.begin(), views.begin() + 6);
  for (const View& v : committed) ev->commit(v);
  // Per-point parameters, varying over the surface.
  std::vector<double> beta(o.surface.texels.size() * 4);
  for (std::size_t i = 0; i < o.surface.texels.size(); ++i) {
    const double z = o.surface.texels[i].position.z();
    const double b[4] = {0.2 + 0.1 * z, -1.0, 0.9 + 0.05 * z, 20 + 10 * z};
    std::copy(b, b + 4, &beta[4 * i]);
  }
  ev->rebase(beta, committed);
  PlanningSurface fresh_surface = o.surface;
  fresh_surface.beta = beta;
  auto fresh = make_cpu_evaluator(fresh_surface, {});
  for (const View& v : committed) fresh->commit(v);
  int differ = 0;
  for (std::size_t i = 0; i < ev->field().size(); ++i)
    differ += ev->field().uncertainty(i) != fresh->field().uncertainty(i);
  EXPECT_EQ(differ, 0);
  const std::vector<View> next(views.begin() + 6, views.begin() + 16);
  std::vector<double> a(next.size()), b(next.size());
  ev->evaluate(next, a);
  fresh->evaluate(next, b);
  EXPECT_EQ(a, b);
  // Not the state at the old parameters.
  auto old = make_cpu_evaluator(o.surface, {});
  for (const View& v : committed) old->commit(v);
  std::vector<double> c(next.size());
  old->evaluate(next, c);
  EXPECT_NE(a, c);
  // Refused: the wrong count, a parameter the model refuses.
  EXPECT_THROW(ev->rebase(std::vector<double>(8, 1.0), committed), std::invalid_argument);
  beta[4 * 3 + 3] = 0.5;
  try {
    ev->rebase(beta, committed);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("point 3: the lobe exponent N must be >= 1"), std::string::npos) << e.what();
  }
}

TEST(CpuEvaluator, RejectsBadOptions) {
  const PreparedObject o = duck(32);
  EvaluatorOptions bad;
  bad.camera_fov = 4.0;  // radians: beyond 180 degrees
  EXPECT_THROW(make_cpu_evaluator(o.surface, bad), std::invalid_argument);
  PlanningSurface incomplete = o.surface;
  incomplete.beta.pop_back();
  EXPECT_THROW(make_cpu_evaluator(incomplete, {}), std::invalid_argument);
}

}  // namespace
}  // namespace gonio::planner
