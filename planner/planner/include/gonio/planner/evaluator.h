#pragma once
// The objective of candidate views (Lensch et al. 2003, Eq. 4/5) and the state it is measured
// against. Implemented on the CPU here and on the GPU in gonio::gpu.

#include <cstddef>
#include <memory>
#include <numbers>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "gonio/base/names.h"
#include "gonio/geometry/atlas.h"
#include "gonio/geometry/visibility.h"
#include "gonio/planner/brdf.h"
#include "gonio/planner/uncertainty.h"

namespace gonio::planner {

// A camera position and a light position, in the object frame (bounding sphere = unit sphere).
// The camera looks at the origin.
struct View {
  Eigen::Vector3d camera = Eigen::Vector3d::Zero();
  Eigen::Vector3d light = Eigen::Vector3d::Zero();
};

// Angle between camera and light as seen from the object's centre.
double separation(const View& view);

enum class Objective {
  spatially_varying,  // sum over points of U(H_i) - U(H_i + dH_i)     (Eq. 5, default)
  homogeneous,        // U(sum_i H_i) - U(sum_i (H_i + dH_i))           (one BRDF for all)
};
inline constexpr std::pair<Objective, std::string_view> kObjectiveNames[] = {
    {Objective::spatially_varying, "spatially-varying"}, {Objective::homogeneous, "homogeneous"}};
constexpr const auto& enum_names(Objective) {
  return kObjectiveNames;
}

// Which evaluator a planning session makes: the CPU's, the GPU's, or a graphics card's where one
// can be used and the CPU's otherwise (gpu::make_evaluator).
enum class EvaluatorKind { cpu, gpu, automatic };
inline constexpr std::pair<EvaluatorKind, std::string_view> kEvaluatorKindNames[] = {
    {EvaluatorKind::cpu, "cpu"}, {EvaluatorKind::gpu, "gpu"}, {EvaluatorKind::automatic, "auto"}};
constexpr const auto& enum_names(EvaluatorKind) {
  return kEvaluatorKindNames;
}

struct EvaluatorOptions {
  UncertaintyOptions uncertainty;
  Objective objective = Objective::spatially_varying;
  // Full field of view of the camera's square image (radians); 0 frames the bounding sphere
  // from wherever the camera is.
  double camera_fov = 0.0;
  // The gain is 0 where camera and light are closer than this (section 6.2).
  double min_separation = 5.0 * std::numbers::pi / 180.0;
  int threads = 0;  // 0: one per hardware thread
  std::string validate() const;
};

// What the objective is evaluated over: the surface points, their current BRDF estimate and
// the visibility of the object's geometry.
struct PlanningSurface {
  std::vector<geometry::Texel> texels;
  // The geometry that occludes (object frame), or null where nothing does; the CPU evaluator
  // asks `visibility`, the GPU evaluator renders the mesh's depth maps with `depth`.
  std::shared_ptr<const geometry::Mesh> mesh;
  geometry::DepthMapOptions depth;
  std::shared_ptr<const geometry::Visibility> visibility;
  std::shared_ptr<const BrdfModel> model;
  std::vector<double> beta;  // texels.size() x model->parameter_count(), row-major

  // Every texel with the same parameters.
  void set_uniform_beta(std::span<const double> b);
};

class Evaluator {
 public:
  virtual ~Evaluator() = default;
  virtual std::string name() const = 0;
  // gains[k] = objective of views[k]; views.size() == gains.size().
  virtual void evaluate(std::span<const View> views, std::span<double> gains) = 0;
  double evaluate(const View& view);
  // Adds the view's samples to every point it sees and lights (as planned: H does not depend
  // on pixel values).
  virtual void commit(const View& view) = 0;
  // New parameters for every point (texels x L, row-major), and the state rebuilt from the
  // committed views at them: what a fresh evaluator at `beta` reaches committing `committed`
  // (the planner after a refit). Throws std::invalid_argument for parameters the model refuses.
  virtual void rebase(std::span<const double> beta, std::span<const View> committed) = 0;
  virtual const UncertaintyField& field() const = 0;
  // Candidates evaluated so far.
  virtual std::size_t evaluations() const = 0;
};

// Throws std::invalid_argument unless beta holds `points` parameter vectors the model accepts.
void check_parameters(const BrdfModel& model, std::size_t points, std::span<const double> beta);

std::unique_ptr<Evaluator> make_cpu_evaluator(PlanningSurface surface, const EvaluatorOptions& options);

}  // namespace gonio::planner
