#include "gonio/planner/search.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <stdexcept>

#include <Eigen/Geometry>

#include "gonio/geometry/optimise.h"

namespace gonio::planner {

namespace {

constexpr double kDegree = std::numbers::pi / 180.0;

double uniform(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * 0x1.0p-53;
}

// Uniformly distributed rotation (Shoemake's method).
Eigen::Matrix3d random_rotation(std::mt19937_64& rng) {
  const double u1 = uniform(rng), u2 = uniform(rng), u3 = uniform(rng);
  const double a = std::sqrt(1 - u1), b = std::sqrt(u1);
  const Eigen::Quaterniond q(b * std::cos(2 * std::numbers::pi * u3), a * std::sin(2 * std::numbers::pi * u2),
                             a * std::cos(2 * std::numbers::pi * u2), b * std::sin(2 * std::numbers::pi * u3));
  return q.normalized().toRotationMatrix();
}

View view_from(const Eigen::VectorXd& x, double distance) {
  return {distance * direction(x[0], x[1]), distance * direction(x[2], x[3])};
}

Eigen::VectorXd angles_of(const View& v) {
  Eigen::VectorXd x(4);
  x << azimuth_of(v.camera), elevation_of(v.camera), azimuth_of(v.light), elevation_of(v.light);
  return x;
}

class Planner final : public ViewStrategy {
 public:
  Planner(const SearchOptions& o, std::shared_ptr<const Reachability> reach, std::shared_ptr<const MotionTime> motion)
      : o_(o), reach_(std::move(reach)), motion_(std::move(motion)), sphere_(fibonacci_sphere(o.sphere_points)) {
    seed_ = o.seed;
  }
  std::string name() const override { return "planner"; }

 protected:
  std::optional<PlannedView> plan(Evaluator& ev, int, std::mt19937_64& rng) override {
    const std::size_t before = ev.evaluations();
    const Eigen::Matrix3d R = random_rotation(rng);
    std::vector<Eigen::Vector3d> positions;
    for (const auto& d : sphere_) positions.push_back(o_.distance * (R * d));
    std::vector<View> pairs;
    for (std::size_t i = 0; i < positions.size(); ++i)
      for (std::size_t j = 0; j < positions.size(); ++j) {
        if (i == j) continue;
        const View v{positions[i], positions[j]};
        if (reach_->reachable(v)) pairs.push_back(v);
      }
    if (pairs.empty()) return std::nullopt;
    std::vector<double> gains(pairs.size());
    ev.evaluate(pairs, gains);
    // What is maximised: the gain, or the gain per second of reaching and taking the view.
    const View* from = at_ ? &*at_ : nullptr;
    auto score = [&](const View& v, double gain) {
      return motion_ ? gain / std::max(motion_->seconds(from, v), 1e-3) : gain;
    };
    std::size_t b = 0;
    double best_score = -std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < pairs.size(); ++k)
      if (const double sc = score(pairs[k], gains[k]); sc > best_score) {
        best_score = sc;
        b = k;
      }
    PlannedView best{pairs[b], gains[b], 0};

    if (o_.refinement != Refinement::none && o_.refine_evaluations > 0) {
      // Minimise the negative score over (camera az, el, light az, el); unreachable views are
      // worse than any reachable one.
      auto f = [&](const Eigen::VectorXd& x) {
        const View v = view_from(x, o_.distance);
        if (!reach_->reachable(v)) return 1e300;
        return -score(v, ev.evaluate(v));
      };
      const double step = 0.5 * std::sqrt(4.0 * std::numbers::pi / o_.sphere_points);
      const Eigen::VectorXd x0 = angles_of(best.view);
      const geometry::MinimiseResult r = o_.refinement == Refinement::nelder_mead
                                             ? geometry::minimise_nelder_mead(f, x0, step, o_.refine_evaluations, rng)
                                             : geometry::minimise_powell(f, x0, step, o_.refine_evaluations);
      if (-r.value > best_score) {
        best.view = view_from(r.x, o_.distance);
        best.gain = motion_ ? ev.evaluate(best.view) : -r.value;
      }
    }
    best.evaluations = ev.evaluations() - before;
    if (!(best.gain > o_.stop_gain)) return std::nullopt;
    return best;
  }

 private:
  SearchOptions o_;
  std::shared_ptr<const Reachability> reach_;
  std::shared_ptr<const MotionTime> motion_;
  std::vector<Eigen::Vector3d> sphere_;
};

// Baselines choose views without looking at the state; their gain is still measured.
class Baseline : public ViewStrategy {
 public:
  Baseline(const SearchOptions& o, std::shared_ptr<const Reachability> reach) : o_(o), reach_(std::move(reach)) {
    seed_ = o.seed;
  }

 protected:
  std::optional<PlannedView> plan(Evaluator& ev, int index, std::mt19937_64& rng) override {
    const std::size_t before = ev.evaluations();
    index_ = index;
    rng_ = &rng;
    for (attempt_ = 0; attempt_ < 10000; ++attempt_) {
      const View v = propose();
      if (!reach_->reachable(v)) continue;
      PlannedView p{v, ev.evaluate(v), 0};
      p.evaluations = ev.evaluations() - before;
      return p;
    }
    throw std::runtime_error(name() + " baseline found no reachable view");
  }

 protected:
  virtual View propose() = 0;
  double clamp_elevation(double e) const { return std::clamp(e, reach_->min_elevation(), reach_->max_elevation()); }
  double uniform() { return gonio::planner::uniform(*rng_); }
  SearchOptions o_;
  std::shared_ptr<const Reachability> reach_;
  std::mt19937_64* rng_ = nullptr;  // the stream of the view being proposed
  int index_ = 0;
  int attempt_ = 0;  // proposals for this view so far that the rig could not reach
};

class RandomViews final : public Baseline {
 public:
  using Baseline::Baseline;
  std::string name() const override { return "random"; }

 private:
  Eigen::Vector3d random_position() {
    const double zlo = std::sin(reach_->min_elevation()), zhi = std::sin(reach_->max_elevation());
    const double el = std::asin(zlo + (zhi - zlo) * uniform());
    return o_.distance * direction(2 * std::numbers::pi * uniform(), el);
  }
  View propose() override { return {random_position(), random_position()}; }
};

// Cameras on a Fibonacci lattice of the reachable band; the light 45 degrees off the camera,
// turning around it by the golden angle from view to view.
class UniformViews final : public Baseline {
 public:
  using Baseline::Baseline;
  std::string name() const override { return "uniform"; }

 private:
  View propose() override {
    const int n = std::max(1, o_.views);
    const int i = index_ % n;
    const double zlo = std::sin(reach_->min_elevation()), zhi = std::sin(reach_->max_elevation());
    const double z = zhi - (zhi - zlo) * (i + 0.5) / n;
    const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
    const Eigen::Vector3d cam = direction(i * golden, std::asin(z));
    const Eigen::Vector3d side = cam.unitOrthogonal();
    // Where the rig cannot reach that light (an arm's limit, the camera in the way), the light
    // turns around the camera at random instead, 30 to 60 degrees off it.
    const double turn = i * golden * 0.5 + (attempt_ > 0 ? 2 * std::numbers::pi * uniform() : 0.0);
    const double off = attempt_ > 0 ? 30.0 + 30.0 * uniform() : 45.0;
    const Eigen::Vector3d axis = Eigen::AngleAxisd(turn, cam) * side;
    Eigen::Vector3d light = Eigen::AngleAxisd(off * kDegree, axis) * cam;
    light = direction(azimuth_of(light), clamp_elevation(elevation_of(light)));
    return {o_.distance * cam, o_.distance * light};
  }
};

// What a person places by hand: cameras within 50 degrees of the front and 40 above the
// horizon, the light 20-60 degrees beside the camera and above it.
class FrontViews final : public Baseline {
 public:
  using Baseline::Baseline;
  std::string name() const override { return "front"; }

 private:
  View propose() override {
    const double az = (100.0 * uniform() - 50.0) * kDegree;
    const double el = clamp_elevation(40.0 * uniform() * kDegree);
    const double side = (uniform() < 0.5 ? -1.0 : 1.0) * (20.0 + 40.0 * uniform()) * kDegree;
    const double lel = clamp_elevation((20.0 + 40.0 * uniform()) * kDegree);
    return {o_.distance * direction(az, el), o_.distance * direction(az + side, lel)};
  }
};

}  // namespace

Eigen::Vector3d direction(double azimuth, double elevation) {
  return {std::cos(elevation) * std::cos(azimuth), std::cos(elevation) * std::sin(azimuth), std::sin(elevation)};
}
double azimuth_of(const Eigen::Vector3d& v) {
  return std::atan2(v.y(), v.x());
}
double elevation_of(const Eigen::Vector3d& v) {
  return std::asin(std::clamp(v.z() / v.norm(), -1.0, 1.0));
}

std::vector<Eigen::Vector3d> fibonacci_sphere(int n) {
  std::vector<Eigen::Vector3d> out;
  const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / n;
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    out.emplace_back(r * std::cos(i * golden), r * std::sin(i * golden), z);
  }
  return out;
}

ElevationLimits::ElevationLimits(double min_elevation, double max_elevation, double min_separation)
    : min_(min_elevation), max_(max_elevation), separation_(min_separation) {
  if (!(min_ >= -std::numbers::pi / 2 - 1e-12 && max_ <= std::numbers::pi / 2 + 1e-12 && min_ < max_))
    throw std::invalid_argument("elevation limits must satisfy -90 <= min < max <= 90 degrees");
}

std::string ElevationLimits::why_unreachable(const View& v) const {
  std::ostringstream why;
  for (const auto& [what, p] : {std::pair{"camera", &v.camera}, std::pair{"light", &v.light}}) {
    const double e = elevation_of(*p);
    if (!std::isfinite(e) || e < min_ - 1e-12 || e > max_ + 1e-12) {
      why << what << " elevation " << e / kDegree << " deg is outside [" << min_ / kDegree << ", " << max_ / kDegree
          << "]";
      return why.str();
    }
  }
  if (separation(v) < separation_) {
    why << "camera and light are " << separation(v) / kDegree << " deg apart, less than " << separation_ / kDegree;
    return why.str();
  }
  return {};
}

std::string SearchOptions::validate() const {
  if (!(distance > 1.0 && std::isfinite(distance))) return "the distance must be more than 1 bounding-sphere radius";
  if (sphere_points < 4 || sphere_points > 2000) return "sphere points must lie in [4, 2000]";
  if (refine_evaluations < 0) return "refinement evaluations must be >= 0";
  if (views <= 0) return "the number of views must be positive";
  if (!std::isfinite(stop_gain)) return "the stopping gain must be a finite number";
  return {};
}

std::mt19937_64 view_rng(std::uint64_t seed, int index) {
  // splitmix64: neighbouring seeds and indices give unrelated streams.
  std::uint64_t z = seed + 0x9e3779b97f4a7c15ull * (static_cast<std::uint64_t>(index) + 1);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return std::mt19937_64(z ^ (z >> 31));
}

std::optional<PlannedView> ViewStrategy::next(Evaluator& evaluator) {
  std::mt19937_64 rng = view_rng(seed_, index_);
  auto p = plan(evaluator, index_, rng);
  if (p) {
    ++index_;
    at_ = p->view;
  }
  return p;
}

namespace {
class ListedViews final : public ViewStrategy {
 public:
  explicit ListedViews(std::vector<View> views) : views_(std::move(views)) {}
  std::string name() const override { return "views"; }

 protected:
  std::optional<PlannedView> plan(Evaluator& ev, int index, std::mt19937_64&) override {
    if (index < 0 || index >= static_cast<int>(views_.size())) return std::nullopt;
    const std::size_t before = ev.evaluations();
    PlannedView p{views_[index], ev.evaluate(views_[index]), 0};
    p.evaluations = ev.evaluations() - before;
    return p;
  }

 private:
  std::vector<View> views_;
};
}  // namespace

std::unique_ptr<ViewStrategy> make_listed_strategy(std::vector<View> views) {
  return std::make_unique<ListedViews>(std::move(views));
}

std::unique_ptr<ViewStrategy> make_strategy(Strategy strategy, const SearchOptions& options,
                                            std::shared_ptr<const Reachability> reach,
                                            std::shared_ptr<const MotionTime> motion) {
  if (auto why = options.validate(); !why.empty()) throw std::invalid_argument(why);
  switch (strategy) {
    case Strategy::planner:
      return std::make_unique<Planner>(options, std::move(reach), std::move(motion));
    case Strategy::random:
      return std::make_unique<RandomViews>(options, std::move(reach));
    case Strategy::uniform:
      return std::make_unique<UniformViews>(options, std::move(reach));
    case Strategy::front:
      return std::make_unique<FrontViews>(options, std::move(reach));
    case Strategy::views:
      break;
  }
  throw std::invalid_argument("the listed views' strategy is make_listed_strategy");
}

}  // namespace gonio::planner
