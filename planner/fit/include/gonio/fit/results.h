#pragma once
// What a user takes away from a fit, written into a folder, each file written beside and renamed
// over so that a reader never sees half of one: svbrdf.exr (rho_d, each lobe's c_xy, c_z, N and a
// fitted mask on the atlas), diffuse.png, fitted.png (the mask in colour), object.obj + object.mtl (the mesh with the
// atlas's UVs, diffuse.png its texture), uncertainty.png and rank.png (what the samples taken say of each texel's
// parameters), report.png and report.json.

#include <filesystem>
#include <functional>
#include <span>
#include <vector>

#include "gonio/fit/fit.h"
#include "gonio/fit/sample_file.h"
#include "gonio/planner/plan.h"

namespace gonio::fit {

// What the planner expected of the surface after a view, for the report's plot: NaN and empty
// where nothing says.
struct PlannedMetrics {
  double median_log10_cov = std::nan("");
  std::vector<double> rank_fraction;
};

// `prior`: the parameters of texels the fit left unfitted (the planner's beta), for the maps of
// uncertainty. Throws std::runtime_error for a file that cannot be written.
void write_results(const std::filesystem::path& dir, const planner::PreparedObject& object, const SvbrdfFit& fit,
                   const SampleSet& samples, std::span<const double> prior,
                   const std::function<PlannedMetrics(int view)>& planned_metrics);

}  // namespace gonio::fit
