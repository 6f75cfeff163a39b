#pragma once
// A planning session: an object prepared for the planner, its evaluator (GPU or CPU), what the
// rig can reach, and the strategy that picks its views. `gonio plan` and goniod's scans both
// open one from PlanningOptions.

#include <cstdint>
#include <memory>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "gonio/geometry/object.h"
#include "gonio/planner/plan.h"
#include "gonio/planner/search.h"

namespace gonio::daemon {

// Every option of the method with its default (docs/method.md).
struct PlanningOptions {
  int atlas = 128;
  geometry::UvSource uv = geometry::UvSource::automatic;
  planner::CovarianceNorm norm = planner::CovarianceNorm::two;
  planner::RankContinuation continuation = planner::RankContinuation::exponential;
  planner::Objective objective = planner::Objective::spatially_varying;
  std::vector<double> beta = {0.3, -0.8, 0.8, 10};
  double distance = 3.0;  // camera and light, bounding-sphere radii (a rig sets its own)
  double fov = 0.0;       // radians; 0 frames the bounding sphere
  double min_separation = 5.0 * std::numbers::pi / 180.0;
  double min_elevation = -std::numbers::pi / 2, max_elevation = std::numbers::pi / 2;
  int threads = 0;
  planner::EvaluatorKind evaluator = planner::EvaluatorKind::automatic;
  planner::Strategy strategy = planner::Strategy::planner;
  std::uint64_t seed = 1;
  int sphere_points = 48;
  planner::Refinement refine = planner::Refinement::nelder_mead;
  int refine_evaluations = 100;
  double stop_gain = 0.0;
  int views = 10;
  // Choose by gain per second of motion and capture from where the rig stands (with a rig's
  // motion times; docs/benchmarks.md, "Motion cost"), instead of by gain alone.
  bool motion_cost = false;

  // A problem with one option: its key as in a scan file's [planner] table.
  std::optional<base::Problem> validate() const;
};

class PlanningSession {
 public:
  // Prepares `mesh` (in the object frame, z up) for planning. `reach`: what the rig can take;
  // null for the elevation band and separation of the options. Throws std::invalid_argument
  // for invalid options, MeshError for a mesh that cannot be sampled. Makes the evaluator, and
  // so its GL context: use the session on the thread that made it.
  // `motion`: the rig's time per view, which the planner weighs when options.motion_cost is set.
  PlanningSession(geometry::Mesh mesh, const PlanningOptions& options,
                  std::shared_ptr<const planner::Reachability> reach = nullptr,
                  std::shared_ptr<const planner::MotionTime> motion = nullptr);

  const PlanningOptions& options() const { return options_; }
  const planner::PreparedObject& object() const { return object_; }
  planner::Evaluator& evaluator() { return *evaluator_; }
  const planner::Reachability& reach() const { return *reach_; }
  // Which evaluator, and why.
  const std::string& evaluator_note() const { return evaluator_note_; }
  // The options' strategy; "views" takes `listed`.
  std::unique_ptr<planner::ViewStrategy> make_strategy(std::vector<planner::View> listed = {}) const;

 private:
  PlanningOptions options_;
  planner::PreparedObject object_;
  std::shared_ptr<const planner::Reachability> reach_;
  std::shared_ptr<const planner::MotionTime> motion_;
  std::unique_ptr<planner::Evaluator> evaluator_;
  std::string evaluator_note_;
};

// One JSON form of a planned or replayed view: camera, light, gain, the metrics, the time.
nlohmann::json to_json(const planner::ViewRecord& record);
nlohmann::json to_json(const Eigen::Vector3d& v);

}  // namespace gonio::daemon
