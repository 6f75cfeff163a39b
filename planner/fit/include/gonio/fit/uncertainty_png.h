#pragma once
#include <string>

#include "gonio/geometry/atlas.h"
#include "gonio/planner/uncertainty.h"

namespace gonio::fit {

// The atlas coloured by log10 ||CoV|| (jet: blue certain, red uncertain), black where a point
// has not reached full rank, white where the atlas holds no surface (the paper's figure 6).
// Throws std::runtime_error when the file cannot be written.
void write_uncertainty_png(const std::string& path, const geometry::SurfaceAtlas& atlas,
                           const planner::UncertaintyField& field);

}  // namespace gonio::fit
