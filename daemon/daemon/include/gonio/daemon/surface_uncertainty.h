#pragma once
// The planner's uncertainty painted on the object's mesh rather than its atlas (the paper's
// figures 6 and 8): an atlas image is unreadable where the atlas is sampled, one texel per point.

#include <array>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "gonio/planner/plan.h"
#include "gonio/planner/uncertainty.h"

namespace gonio::daemon {

// The object as the planner sees it: normalised to its bounding sphere, in the frame (and the
// units) of the views' camera and light positions.
struct SurfaceMesh {
  std::vector<Eigen::Vector3f> positions;
  std::vector<std::array<int, 3>> triangles;
};

// Per triangle of the mesh, after view `index` of scan `scan` was planned and committed.
struct SurfaceUncertainty {
  std::string scan;
  int index = -1;
  int parameters = 0;  // L: a point has full rank at rank L
  std::shared_ptr<const SurfaceMesh> mesh;
  // The lowest rank among the triangle's texels, and the mean of log10 ||CoV|| over them where
  // that rank is L (NaN otherwise). A triangle that holds no texel (a sampled atlas) takes the
  // values of the triangles around it.
  std::vector<int> rank;
  std::vector<float> log10_cov;
};

// Paints an object's uncertainty field; made once per object (it keeps the mesh's adjacency).
class SurfacePainter {
 public:
  explicit SurfacePainter(const planner::PreparedObject& object);
  SurfaceUncertainty paint(const planner::UncertaintyField& field, const std::string& scan, int index) const;

 private:
  std::shared_ptr<const SurfaceMesh> mesh_;
  std::vector<int> texel_triangle_;
  std::vector<std::vector<int>> neighbours_;  // triangles sharing a vertex, per triangle
};

}  // namespace gonio::daemon
