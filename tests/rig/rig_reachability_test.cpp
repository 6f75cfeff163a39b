#include "gonio/rig/rig_reachability.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "../rig_files.h"
#include "gonio/motion/modbus_axis.h"
#include "gonio/planner/brdf.h"
#include "gonio/planner/plan.h"

namespace gonio::rig {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

using gonio::test::sim_rig;

TEST(RigReachability, AgreesWithTheKinematicsAndLimits) {
  const drivers::RigConfig rig = sim_rig();
  const RigReachability reach(rig);
  const drivers::GantryKinematics k(rig);
  EXPECT_NEAR(reach.min_elevation(), -10 * kDeg, 1e-12);
  EXPECT_NEAR(reach.max_elevation(), 85 * kDeg, 1e-12);
  std::mt19937_64 rng(4);
  std::normal_distribution<double> n(0.0, 1.0);
  int reachable = 0, refused = 0;
  for (int i = 0; i < 3000; ++i) {
    const planner::View v{Eigen::Vector3d(n(rng), n(rng), n(rng)), Eigen::Vector3d(n(rng), n(rng), n(rng))};
    const auto j = reach.joints(v);
    if (!j) {
      ++refused;
      EXPECT_FALSE(reach.why_unreachable(v).empty());
      continue;
    }
    ++reachable;
    for (auto role : {drivers::AxisRole::turntable, drivers::AxisRole::camera_elevation,
                      drivers::AxisRole::light_azimuth, drivers::AxisRole::light_elevation}) {
      EXPECT_GE((*j)[role], rig.axis(role).soft_min - 1e-12);
      EXPECT_LE((*j)[role], rig.axis(role).soft_max + 1e-12);
    }
    const auto pose = k.forward(*j);  // the arms point where the planner asked
    EXPECT_LT((pose.camera_in_object.normalized() - v.camera.normalized()).norm(), 1e-9);
    EXPECT_LT((pose.light_in_object.normalized() - v.light.normalized()).norm(), 1e-9);
  }
  EXPECT_GT(reachable, 500);
  EXPECT_GT(refused, 500);
  const std::string below = reach.why_unreachable({Eigen::Vector3d(1, 0, -1.7), Eigen::Vector3d(0, 1, 0.5)});
  EXPECT_NE(below.find("camera_arm would go to -59.5"), std::string::npos) << below;
  const std::string close = reach.why_unreachable({Eigen::Vector3d(1, 0, 0.3), Eigen::Vector3d(1, 0.05, 0.3)});
  EXPECT_NE(close.find("apart, less than the minimum 8 deg"), std::string::npos) << close;
}

// Each strategy's plan of 24 views, taken in order as the engine takes them (each view's joints
// the turn nearest the last view's), is reachable view by view. (The uniform lattice's 17th view
// was not: the turn nearest the 16th's would pass a soft limit that another turn of the same pose
// keeps within, and the scan failed there.)
TEST(RigReachability, EveryStrategysPlanIsReachableInTheOrderTaken) {
  const drivers::RigConfig rig = sim_rig();
  auto reach = std::make_shared<RigReachability>(rig);
  const auto o = planner::prepare_object("sphere", {.resolution = 16}, std::make_shared<planner::LafortuneModel>(),
                                         planner::kPaperBeta);
  for (const std::string strategy : {"uniform", "random", "front"}) {
    auto ev = planner::make_cpu_evaluator(o.surface, {});
    planner::SearchOptions so;
    so.views = 24;
    so.distance = rig.camera_radius / 0.12;
    auto s = planner::make_strategy(base::parse_enum<planner::Strategy>(strategy), so, reach);
    const auto views = planner::plan_views(*ev, *s, 24);
    ASSERT_EQ(views.size(), 24u) << strategy;
    drivers::Joints near;
    for (std::size_t k = 0; k < views.size(); ++k) {
      const auto j = reach->joints(views[k].view, near);
      ASSERT_TRUE(j.has_value()) << strategy << " view " << k << ": " << reach->why_unreachable(views[k].view)
                                 << " camera " << views[k].view.camera.transpose() << " light "
                                 << views[k].view.light.transpose();
      near = *j;
    }
  }
}

TEST(RigReachability, ThePlannerKeepsToTheRig) {
  const drivers::RigConfig rig = sim_rig();
  auto reach = std::make_shared<RigReachability>(rig);
  const auto o = planner::prepare_object("sphere", {.resolution = 32}, std::make_shared<planner::LafortuneModel>(),
                                         planner::kPaperBeta);
  for (const std::string strategy : {"planner", "uniform", "random", "front"}) {
    auto ev = planner::make_cpu_evaluator(o.surface, {});
    planner::SearchOptions so;
    so.views = 4;
    so.distance = rig.camera_radius / 0.12;  // the simulator's torus, 120 mm
    auto s = planner::make_strategy(base::parse_enum<planner::Strategy>(strategy), so, reach);
    const auto views = planner::plan_views(*ev, *s, 4);
    ASSERT_EQ(views.size(), 4u) << strategy;
    for (const auto& r : views) EXPECT_EQ(reach->why_unreachable(r.view), "") << strategy;
  }
}

TEST(RigMotionTime, IsTheSlowestAxissTrapezoidPlusTheCapture) {
  const drivers::RigConfig rig = sim_rig();
  auto reach = std::make_shared<RigReachability>(rig);
  drivers::Joints home;
  for (const auto& a : rig.axes) home[a.role] = a.home_position;
  const RigMotionTime motion(reach, home, 0.25);
  const double d = rig.camera_radius / 0.12;
  const planner::View a{d * planner::direction(0.3, 20 * kDeg), d * planner::direction(1.2, 40 * kDeg)};
  const planner::View b{d * planner::direction(-0.9, 50 * kDeg), d * planner::direction(2.5, 10 * kDeg)};
  ASSERT_EQ(reach->why_unreachable(a), "");
  ASSERT_EQ(reach->why_unreachable(b), "");
  EXPECT_DOUBLE_EQ(motion.seconds(&a, a), 0.25) << "staying put costs the capture only";
  const drivers::Joints ja = *reach->joints(a, home), jb = *reach->joints(b, ja);
  double slowest = 0;
  for (const auto& axis : rig.axes)
    slowest = std::max(
        slowest, drivers::trapezoid_time(jb[axis.role] - ja[axis.role], axis.max_velocity, axis.max_acceleration));
  EXPECT_GT(slowest, 0.5);
  EXPECT_DOUBLE_EQ(motion.seconds(&a, b), slowest + 0.25);
  EXPECT_GT(motion.seconds(nullptr, a), 0.25) << "the first view is reached from home";
  const planner::View below{d * planner::direction(0, -60 * kDeg), d * planner::direction(1, 30 * kDeg)};
  ASSERT_NE(reach->why_unreachable(below), "");
  EXPECT_EQ(motion.seconds(&a, below), std::numeric_limits<double>::infinity());
}

}  // namespace
}  // namespace gonio::rig
