// Scan time, planned by gain and by gain per second: views of Debian's Stanford bunny (opencv-doc;
// 128² atlas) on the simulator's rig (config/sim.toml: what it reaches, its axes' trapezoids),
// planned and committed one after another, each view's time the trapezoidal move from the view
// before (from home for the first) plus a capture. Prints when 10, 25 and 50 % of the points
// first reach full rank, in views and in seconds, for both planners and several seeds:
//
//   build/tests/bench/scan_time_bench [SEEDS] [MAX_VIEWS] [CAPTURE_SECONDS]
//
// Defaults: 3 seeds, 80 views, 0.11 s per capture (scan_bench's mean on the simulated rig).
// Planning time is not counted: the engine plans each view while the gantry takes the one before.

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "gonio/daemon/planning_session.h"
#include "gonio/device/rig_config.h"
#include "gonio/rig/rig_reachability.h"

namespace gd = gonio::daemon;
namespace gp = gonio::planner;

namespace {

const char* kBunny = "/usr/share/doc/opencv-doc/examples/viz/data/bunny.ply";
constexpr double kTargets[] = {0.10, 0.25, 0.50};

struct Reached {
  int views = -1;  // -1: not within the views planned
  double seconds = 0;
};

}  // namespace

int main(int argc, char** argv) {
  const int seeds = argc > 1 ? std::max(1, std::atoi(argv[1])) : 3;
  const int max_views = argc > 2 ? std::max(1, std::atoi(argv[2])) : 80;
  const double capture = argc > 3 ? std::atof(argv[3]) : 0.11;
  if (!std::filesystem::exists(kBunny)) {
    std::fprintf(stderr, "no %s: install Debian's opencv-doc (.ci/install-deps)\n", kBunny);
    return 2;
  }
  const auto rig = gonio::drivers::RigConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  auto reach = std::make_shared<gonio::rig::RigReachability>(rig);
  gonio::drivers::Joints home;
  for (const auto& a : rig.axes) home[a.role] = a.home_position;
  auto motion = std::make_shared<gonio::rig::RigMotionTime>(reach, home, capture);
  const gonio::geometry::LoadedObject object = gonio::geometry::load_object(
      {.mesh = kBunny, .units = gonio::geometry::LengthUnit::m, .up = gonio::geometry::UpAxis::y});

  std::printf("bunny, 128² atlas, sim rig, %.2f s per capture: views / seconds to full rank on 10 %%, 25 %%, 50 %%\n",
              capture);
  for (int seed = 1; seed <= seeds; ++seed)
    for (bool weigh_motion : {false, true}) {
      gd::PlanningOptions po;
      po.evaluator = gp::EvaluatorKind::cpu;
      po.seed = static_cast<std::uint64_t>(seed);
      po.views = max_views;
      po.motion_cost = weigh_motion;
      po.distance = rig.camera_radius / object.radius;
      gd::PlanningSession session(object.mesh, po, reach, motion);
      auto strategy = session.make_strategy();
      gp::Evaluator& ev = session.evaluator();
      std::vector<Reached> reached(std::size(kTargets));
      double seconds = 0;
      std::optional<gp::View> at;
      int v = 0;
      for (; v < max_views && reached.back().views < 0; ++v) {
        const auto p = strategy->next(ev);
        if (!p) break;
        seconds += motion->seconds(at ? &*at : nullptr, p->view);
        at = p->view;
        ev.commit(p->view);
        const double full = gp::summarise(ev.field()).rank_fraction.back();
        for (std::size_t t = 0; t < reached.size(); ++t)
          if (reached[t].views < 0 && full >= kTargets[t]) reached[t] = {v + 1, seconds};
      }
      std::printf("seed %d, %-16s", seed, weigh_motion ? "gain per second:" : "gain:");
      for (const Reached& r : reached)
        if (r.views < 0)
          std::printf("  -- (not in %d views, %.1f s)", v, seconds);
        else
          std::printf("  %3d views %6.1f s", r.views, r.seconds);
      std::printf("\n");
      std::fflush(stdout);
    }
  return 0;
}
