#include "gonio/daemon/planning_session.h"

#include <cmath>

#include <nlohmann/json.hpp>

#include "gonio/gpu/gpu_evaluator.h"

namespace gonio::daemon {

namespace gp = gonio::planner;

std::optional<base::Problem> PlanningOptions::validate() const {
  auto problem = [](std::string key, std::string message) {
    return std::optional<base::Problem>(base::Problem{std::move(key), std::move(message)});
  };
  if (atlas < 8 || atlas > 4096) return problem("atlas", "must lie in [8, 4096] texels per side");
  if (auto why = gp::LafortuneModel().check(beta); !why.empty()) return problem("beta", why);
  if (!(distance > 1.0) || !std::isfinite(distance))
    return problem("distance", "must be more than 1 (bounding-sphere radii)");
  if (!(fov >= 0.0 && fov < std::numbers::pi)) return problem("fov", "must lie in (0, 180) degrees");
  if (!(min_separation >= 0.0 && min_separation < std::numbers::pi))
    return problem("min_separation", "must lie in [0, 180) degrees");
  if (!(min_elevation >= -std::numbers::pi / 2 && max_elevation <= std::numbers::pi / 2 &&
        min_elevation < max_elevation))
    return problem("min_elevation", "the elevations must satisfy -90 <= min < max <= 90 degrees");
  if (threads < 0) return problem("threads", "must be 0 (all cores) or more");
  if (sphere_points < 4 || sphere_points > 2000) return problem("sphere_points", "must lie in [4, 2000]");
  if (refine_evaluations < 0) return problem("refine_evaluations", "must be 0 or more");
  if (!std::isfinite(stop_gain)) return problem("stop_gain", "must be a finite number");
  if (views <= 0) return problem("views", "must be a positive number of views");
  return std::nullopt;
}

PlanningSession::PlanningSession(geometry::Mesh mesh, const PlanningOptions& o,
                                 std::shared_ptr<const gp::Reachability> reach,
                                 std::shared_ptr<const gp::MotionTime> motion)
    : options_(o), reach_(std::move(reach)), motion_(std::move(motion)) {
  if (auto p = o.validate()) throw std::invalid_argument(p->key + " " + p->message);
  gp::EvaluatorOptions eo;
  eo.uncertainty.norm = o.norm;
  eo.uncertainty.continuation = o.continuation;
  eo.objective = o.objective;
  eo.camera_fov = o.fov;
  eo.min_separation = o.min_separation;
  eo.threads = o.threads;
  if (auto why = eo.validate(); !why.empty()) throw std::invalid_argument(why);
  if (!reach_) reach_ = std::make_shared<gp::ElevationLimits>(o.min_elevation, o.max_elevation, o.min_separation);
  geometry::AtlasOptions atlas;
  atlas.resolution = o.atlas;
  atlas.uv = o.uv;
  object_ = gp::prepare_object(std::move(mesh), atlas, std::make_shared<gp::LafortuneModel>(), o.beta);
  evaluator_ = gonio::gpu::make_evaluator(o.evaluator, object_.surface, eo, &evaluator_note_);
}

std::unique_ptr<gp::ViewStrategy> PlanningSession::make_strategy(std::vector<gp::View> listed) const {
  if (options_.strategy == gp::Strategy::views) return gp::make_listed_strategy(std::move(listed));
  gp::SearchOptions so;
  so.distance = options_.distance;
  so.sphere_points = options_.sphere_points;
  so.refinement = options_.refine;
  so.refine_evaluations = options_.refine_evaluations;
  so.stop_gain = options_.stop_gain;
  so.views = options_.views;
  so.seed = options_.seed;
  return gp::make_strategy(options_.strategy, so, reach_, options_.motion_cost ? motion_ : nullptr);
}

nlohmann::json to_json(const Eigen::Vector3d& v) {
  return nlohmann::json::array({v.x(), v.y(), v.z()});
}

nlohmann::json to_json(const gp::ViewRecord& r) {
  return {{"camera", to_json(r.view.camera)},
          {"light", to_json(r.view.light)},
          {"gain", r.gain},
          {"rank_fraction", r.metrics.rank_fraction},
          {"mean_rank", r.metrics.mean_rank},
          {"seen_fraction", r.metrics.seen_fraction},
          {"median_log10_cov", r.metrics.median_log10_cov},
          {"plan_seconds", r.plan_seconds},
          {"evaluations", r.evaluations}};
}

}  // namespace gonio::daemon
