#pragma once
// Planning over an object: the object prepared for the planner, views planned or replayed one after
// another, and what each view left behind.

#include <functional>
#include <span>
#include <string_view>
#include <vector>

#include "gonio/geometry/atlas.h"
#include "gonio/geometry/mesh.h"
#include "gonio/planner/evaluator.h"
#include "gonio/planner/search.h"

namespace gonio::planner {

// The state of the surface after a view, over the valid texels.
struct ViewMetrics {
  std::vector<double> rank_fraction;  // parameters() + 1 entries: fraction at rank 0 ... L
  double mean_rank = 0.0;
  double seen_fraction = 0.0;  // observed by at least one view
  // Median of log10 of the rank-continued uncertainty: unseen and rank-deficient points count
  // as very uncertain.
  double median_log10_cov = 0.0;
};
ViewMetrics summarise(const UncertaintyField& field);

struct ViewRecord {
  View view;
  double gain = 0.0;
  std::size_t evaluations = 0;
  double plan_seconds = 0.0;
  ViewMetrics metrics;
};

using ViewCallback = std::function<void(const ViewRecord&)>;

// Plans and commits up to `views` views (fewer if the strategy stops).
std::vector<ViewRecord> plan_views(Evaluator& evaluator, ViewStrategy& strategy, int views,
                                   const ViewCallback& on_view = {});
// Commits the given views in order, measuring each one's gain first.
std::vector<ViewRecord> replay_views(Evaluator& evaluator, std::span<const View> views,
                                     const ViewCallback& on_view = {});

// A mesh in its object frame with its atlas, and the planning surface over it.
struct PreparedObject {
  geometry::Mesh mesh;  // normalised to the unit bounding sphere
  double radius = 1.0;  // the bounding sphere's radius in the mesh file's units
  geometry::SurfaceAtlas atlas;
  PlanningSurface surface;
};

// How the CPU side decides what a position sees and lights.
enum class VisibilityMethod {
  rays,        // occlusion rays through a BVH (RayVisibility): the default
  depth_maps,  // shadow maps (DepthMapVisibility), as the GPU evaluator renders them
};

// Loads (or makes, for a built-in name) the mesh, samples its atlas, sets up visibility and one
// parameter vector for every texel.
PreparedObject prepare_object(std::string_view mesh, const geometry::AtlasOptions& atlas,
                              std::shared_ptr<const BrdfModel> model, std::span<const double> beta,
                              VisibilityMethod visibility = VisibilityMethod::rays);
// The same for a mesh already loaded (and oriented).
PreparedObject prepare_object(geometry::Mesh mesh, const geometry::AtlasOptions& atlas,
                              std::shared_ptr<const BrdfModel> model, std::span<const double> beta,
                              VisibilityMethod visibility = VisibilityMethod::rays);

// The one-pixel object of section 5: one point at the origin with normal +z; nothing occludes.
PlanningSurface one_pixel_surface(std::shared_ptr<const BrdfModel> model, std::span<const double> beta);

}  // namespace gonio::planner
