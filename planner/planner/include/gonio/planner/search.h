#pragma once
// Where to look next: the planner (discrete search on a randomly rotated sphere, then local
// refinement; section 5.1) and the baselines it is judged against.

#include <cstdint>
#include <memory>
#include <numbers>
#include <optional>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "gonio/base/names.h"
#include "gonio/planner/evaluator.h"

namespace gonio::planner {

// Unit direction from azimuth (about z, from +x) and elevation (from the xy plane), radians.
Eigen::Vector3d direction(double azimuth, double elevation);
double azimuth_of(const Eigen::Vector3d& v);
double elevation_of(const Eigen::Vector3d& v);
// n near-uniform unit directions (Fibonacci lattice).
std::vector<Eigen::Vector3d> fibonacci_sphere(int n);

// Which views the rig can take. The gantry's kinematics implement this later.
class Reachability {
 public:
  virtual ~Reachability() = default;
  // Empty when reachable, else why not. Views come as the planner makes them: positions in the
  // object frame whose directions from the centre matter.
  virtual std::string why_unreachable(const View& view) const = 0;
  bool reachable(const View& view) const { return why_unreachable(view).empty(); }
  // The band of elevations (radians) camera and light can have, for strategies that sample it.
  virtual double min_elevation() const = 0;
  virtual double max_elevation() const = 0;
};

// Camera and light each within an elevation band, and apart by at least a minimum angle.
class ElevationLimits final : public Reachability {
 public:
  ElevationLimits(double min_elevation, double max_elevation, double min_separation);
  std::string why_unreachable(const View& view) const override;
  double min_elevation() const override { return min_; }
  double max_elevation() const override { return max_; }
  double min_separation() const { return separation_; }

 private:
  double min_, max_, separation_;
};

// Seconds the rig takes to go to a view and take it, for planning by gain per second.
class MotionTime {
 public:
  virtual ~MotionTime() = default;
  // Moving from `from` (null: where the rig starts a scan) to `to`, plus capturing `to`;
  // infinite where `to` cannot be reached.
  virtual double seconds(const View* from, const View& to) const = 0;
};

enum class Refinement { none, nelder_mead, powell };
inline constexpr std::pair<Refinement, std::string_view> kRefinementNames[] = {
    {Refinement::nelder_mead, "nelder-mead"}, {Refinement::powell, "powell"}, {Refinement::none, "none"}};
constexpr const auto& enum_names(Refinement) {
  return kRefinementNames;
}

struct SearchOptions {
  double distance = 3.0;   // of camera and light from the centre, in bounding-sphere radii
  int sphere_points = 48;  // the discretised sphere; its ordered pairs are the candidates
  Refinement refinement = Refinement::nelder_mead;
  int refine_evaluations = 100;
  double stop_gain = 0.0;  // the planner stops once the best gain is not above this
  int views = 10;          // planned in all (sets the spacing of the uniform baseline)
  std::uint64_t seed = 1;
  std::string validate() const;
};

struct PlannedView {
  View view;
  double gain = 0.0;
  std::size_t evaluations = 0;  // candidates evaluated to choose it
};

// Each view's random choices come from the seed and the view's index alone, so a scan resumed
// at view k (its state rebuilt from views 0 ... k-1) plans what an uninterrupted one would.
class ViewStrategy {
 public:
  virtual ~ViewStrategy() = default;
  virtual std::string name() const = 0;
  // The next view (index() of them planned before it) for the evaluator's current state;
  // nullopt when the strategy stops.
  std::optional<PlannedView> next(Evaluator& evaluator);
  int index() const { return index_; }
  // Plans view `index` next, as after that many views.
  void seek(int index) { index_ = index; }
  // Where the rig stands: the last view planned (next() keeps it), or null before the first.
  // A strategy that weighs motion plans from here; a resumed scan sets it to its last view.
  void arms_at(const View* view) { at_ = view ? std::optional<View>(*view) : std::nullopt; }

 protected:
  virtual std::optional<PlannedView> plan(Evaluator& evaluator, int index, std::mt19937_64& rng) = 0;
  std::uint64_t seed_ = 1;
  std::optional<View> at_;

 private:
  int index_ = 0;
};

// The random stream of view `index` of a scan seeded `seed` (splitmix64 of both).
std::mt19937_64 view_rng(std::uint64_t seed, int index);

// How the views of a scan are chosen: the planner, or a baseline (random, a uniform lattice,
// the front half), or a list given in advance.
enum class Strategy { planner, random, uniform, front, views };
inline constexpr std::pair<Strategy, std::string_view> kStrategyNames[] = {{Strategy::planner, "planner"},
                                                                           {Strategy::random, "random"},
                                                                           {Strategy::uniform, "uniform"},
                                                                           {Strategy::front, "front"},
                                                                           {Strategy::views, "views"}};
constexpr const auto& enum_names(Strategy) {
  return kStrategyNames;
}

// "planner", "random", "uniform" (Fibonacci cameras, light at a fixed offset turning around
// them) or "front" (views bunched at the object's front, light from above, as placed by hand;
// the front is +x). Throws std::invalid_argument for Strategy::views (make_listed_strategy).
// With `motion`, the planner chooses by gain per second of motion and capture from where the
// rig stands, instead of by gain (the baselines ignore it).
std::unique_ptr<ViewStrategy> make_strategy(Strategy strategy, const SearchOptions& options,
                                            std::shared_ptr<const Reachability> reach,
                                            std::shared_ptr<const MotionTime> motion = nullptr);
// Takes the given views in order (their gains measured), then stops.
std::unique_ptr<ViewStrategy> make_listed_strategy(std::vector<View> views);

}  // namespace gonio::planner
