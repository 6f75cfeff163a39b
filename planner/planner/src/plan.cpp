#include "gonio/planner/plan.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

namespace gonio::planner {

ViewMetrics summarise(const UncertaintyField& field) {
  ViewMetrics m;
  const int L = field.parameters();
  m.rank_fraction.assign(L + 1, 0.0);
  const std::size_t n = field.size();
  if (n == 0) return m;
  std::vector<double> logs(n);
  std::size_t seen = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const int k = field.rank(i);
    m.rank_fraction[k] += 1.0;
    m.mean_rank += k;
    seen += field.samples(i) > 0;
    logs[i] = std::log10(field.uncertainty(i));
  }
  for (double& f : m.rank_fraction) f /= double(n);
  m.mean_rank /= double(n);
  m.seen_fraction = double(seen) / double(n);
  const std::size_t mid = n / 2;
  std::nth_element(logs.begin(), logs.begin() + mid, logs.end());
  double median = logs[mid];
  if (n % 2 == 0) median = 0.5 * (median + *std::max_element(logs.begin(), logs.begin() + mid));
  m.median_log10_cov = median;
  return m;
}

std::vector<ViewRecord> plan_views(Evaluator& evaluator, ViewStrategy& strategy, int views,
                                   const ViewCallback& on_view) {
  std::vector<ViewRecord> out;
  for (int v = 0; v < views; ++v) {
    const auto start = std::chrono::steady_clock::now();
    const auto planned = strategy.next(evaluator);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (!planned) break;
    evaluator.commit(planned->view);
    ViewRecord r{planned->view, planned->gain, planned->evaluations, seconds, summarise(evaluator.field())};
    if (on_view) on_view(r);
    out.push_back(std::move(r));
  }
  return out;
}

std::vector<ViewRecord> replay_views(Evaluator& evaluator, std::span<const View> views, const ViewCallback& on_view) {
  std::vector<ViewRecord> out;
  for (const View& v : views) {
    const auto start = std::chrono::steady_clock::now();
    const double gain = evaluator.evaluate(v);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    evaluator.commit(v);
    ViewRecord r{v, gain, 1, seconds, summarise(evaluator.field())};
    if (on_view) on_view(r);
    out.push_back(std::move(r));
  }
  return out;
}

PreparedObject prepare_object(std::string_view mesh_name, const geometry::AtlasOptions& atlas_options,
                              std::shared_ptr<const BrdfModel> model, std::span<const double> beta,
                              VisibilityMethod visibility) {
  if (auto why = model->check(beta); !why.empty()) throw std::invalid_argument(why);
  return prepare_object(geometry::load_mesh_or_builtin(mesh_name), atlas_options, std::move(model), beta, visibility);
}

PreparedObject prepare_object(geometry::Mesh mesh, const geometry::AtlasOptions& atlas_options,
                              std::shared_ptr<const BrdfModel> model, std::span<const double> beta,
                              VisibilityMethod visibility) {
  if (auto why = model->check(beta); !why.empty()) throw std::invalid_argument(why);
  PreparedObject o;
  o.mesh = std::move(mesh);
  o.radius = geometry::normalise_to_unit_sphere(o.mesh);
  o.atlas = geometry::build_atlas(o.mesh, atlas_options);
  o.surface.texels = o.atlas.texels;
  o.surface.mesh = std::make_shared<const geometry::Mesh>(o.mesh);
  o.surface.depth.resolution = std::clamp(atlas_options.resolution, 256, 1024);
  if (visibility == VisibilityMethod::rays)
    o.surface.visibility = std::make_shared<geometry::RayVisibility>(o.mesh, o.atlas.texels);
  else
    o.surface.visibility = std::make_shared<geometry::DepthMapVisibility>(o.mesh, o.atlas.texels, o.surface.depth);
  o.surface.model = std::move(model);
  o.surface.set_uniform_beta(beta);
  return o;
}

PlanningSurface one_pixel_surface(std::shared_ptr<const BrdfModel> model, std::span<const double> beta) {
  if (auto why = model->check(beta); !why.empty()) throw std::invalid_argument(why);
  geometry::Texel t;
  t.position = Eigen::Vector3d::Zero();
  t.normal = Eigen::Vector3d::UnitZ();
  t.tangent = Eigen::Vector3d::UnitX();
  t.bitangent = Eigen::Vector3d::UnitY();
  t.area = 1.0;
  PlanningSurface s;
  s.texels = {t};
  s.visibility = std::make_shared<geometry::UnoccludedVisibility>(s.texels);
  s.model = std::move(model);
  s.set_uniform_beta(beta);
  return s;
}

}  // namespace gonio::planner
