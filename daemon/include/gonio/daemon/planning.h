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

#include "gonio/planner/scan.h"
#include "gonio/planner/search.h"

namespace gonio::daemon {

// The object of a scan: its mesh, the mesh file's length unit and up axis, and how it stands on
// the turntable (its bounding sphere's centre over the turntable's axis, at the arms' centre).
struct ObjectSpec {
  std::string mesh;          // a file (OBJ, PLY, OFF, STL) or a built-in shape (sphere, torus)
  std::string units = "mm";  // mm | cm | m | in
  std::string up = "z";      // z | y (the OBJ and glTF convention)
  double turn = 0.0;         // about the turntable's axis at turntable angle 0, radians
  double radius = 0.0;       // the bounding sphere's radius, metres; 0: from the mesh and its units
  // Where its centre (the centre of its bounding box, turned by `turn` and upright by `up`)
  // stands from the rig's centre (the arms' aim), in the turntable's frame, metres: it turns
  // with the turntable. `gonio rig placement` measures it with `turn`; a new turn moves the
  // box's centre on the object, so measure both again.
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  // What is wrong (key and message), or nothing.
  std::optional<std::pair<std::string, std::string>> validate() const;
};

struct LoadedObject {
  planner::Mesh mesh;   // oriented (z up, turned), in the file's units
  double radius = 0.0;  // metres; 0 for a built-in shape whose size was not given
};
// Throws MeshError for a mesh that cannot be read, std::invalid_argument for a bad spec.
LoadedObject load_object(const ObjectSpec& spec);

// Every option of the method with its default (docs/method.md).
struct PlanningOptions {
  int atlas = 128;
  planner::UvSource uv = planner::UvSource::automatic;
  planner::CovarianceNorm norm = planner::CovarianceNorm::two;
  planner::RankContinuation continuation = planner::RankContinuation::exponential;
  planner::Objective objective = planner::Objective::spatially_varying;
  std::vector<double> beta = {0.3, -0.8, 0.8, 10};
  double distance = 3.0;  // camera and light, bounding-sphere radii (a rig sets its own)
  double fov = 0.0;       // radians; 0 frames the bounding sphere
  double min_separation = 5.0 * std::numbers::pi / 180.0;
  double min_elevation = -std::numbers::pi / 2, max_elevation = std::numbers::pi / 2;
  int threads = 0;
  std::string evaluator = "auto";
  std::string strategy = "planner";  // planner | random | uniform | front | views (listed)
  std::uint64_t seed = 1;
  int sphere_points = 48;
  planner::Refinement refine = planner::Refinement::nelder_mead;
  int refine_evaluations = 100;
  double stop_gain = 0.0;
  int views = 10;
  // Choose by gain per second of motion and capture from where the rig stands (with a rig's
  // motion times; docs/benchmarks.md, "Motion cost"), instead of by gain alone.
  bool motion_cost = false;

  // A problem with one option: its key (as in a scan file's [planner] table) and what is wrong.
  struct Problem {
    std::string key, message;
  };
  std::optional<Problem> validate() const;
};

class PlanningSession {
 public:
  // Prepares `mesh` (in the object frame, z up) for planning. `reach`: what the rig can take;
  // null for the elevation band and separation of the options. Throws std::invalid_argument
  // for invalid options, MeshError for a mesh that cannot be sampled. Makes the evaluator, and
  // so its GL context: use the session on the thread that made it.
  // `motion`: the rig's time per view, which the planner weighs when options.motion_cost is set.
  PlanningSession(planner::Mesh mesh, const PlanningOptions& options,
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
