#pragma once
// A chart atlas for a mesh without usable UVs: the surface cut into charts of like normal, each
// flattened by CGAL's least-squares conformal map (LSCM), scaled to its true area and packed on
// the atlas with gutters between charts, so that texels stand for equal areas and maps exported
// on it filter cleanly in any viewer.

#include <vector>

#include <Eigen/Core>

#include "gonio/geometry/mesh.h"

namespace gonio::geometry {

struct ChartLayout {
  std::vector<Eigen::Vector2d> uv;  // per triangle corner, atlas pixels (y down)
  std::size_t charts = 0;
};

// `gutter`: empty texels kept around each chart. Throws MeshError where the charts cannot be
// packed at even one texel per chart.
ChartLayout chart_layout(const Mesh& mesh, int resolution, int gutter = 2);

}  // namespace gonio::geometry
