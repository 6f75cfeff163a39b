#include "gonio/daemon/surface_uncertainty.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace gonio::daemon {

namespace {
// Rings of neighbours a triangle without texels looks through for values: a sampled atlas of
// n texels on a mesh of m > n triangles leaves gaps of about m / n triangles.
constexpr int kFillPasses = 16;
}  // namespace

SurfacePainter::SurfacePainter(const planner::PreparedObject& object) {
  auto mesh = std::make_shared<SurfaceMesh>();
  for (const auto& p : object.mesh.positions) mesh->positions.push_back(p.cast<float>());
  mesh->triangles = object.mesh.triangles;
  for (const auto& t : object.surface.texels) texel_triangle_.push_back(t.triangle);
  std::vector<std::vector<int>> at_vertex(mesh->positions.size());
  for (std::size_t t = 0; t < mesh->triangles.size(); ++t)
    for (int v : mesh->triangles[t]) at_vertex[static_cast<std::size_t>(v)].push_back(static_cast<int>(t));
  neighbours_.resize(mesh->triangles.size());
  for (std::size_t t = 0; t < mesh->triangles.size(); ++t) {
    auto& n = neighbours_[t];
    for (int v : mesh->triangles[t])
      for (int u : at_vertex[static_cast<std::size_t>(v)])
        if (u != static_cast<int>(t)) n.push_back(u);
    std::sort(n.begin(), n.end());
    n.erase(std::unique(n.begin(), n.end()), n.end());
  }
  mesh_ = std::move(mesh);
}

SurfaceUncertainty SurfacePainter::paint(const planner::UncertaintyField& field, const std::string& scan,
                                         int index) const {
  const std::size_t T = mesh_->triangles.size();
  const int L = field.parameters();
  SurfaceUncertainty s;
  s.scan = scan;
  s.index = index;
  s.parameters = L;
  s.mesh = mesh_;
  constexpr int kNone = -1;
  s.rank.assign(T, kNone);
  std::vector<double> sum(T, 0.0);
  std::vector<int> count(T, 0);
  for (std::size_t i = 0; i < field.size() && i < texel_triangle_.size(); ++i) {
    const auto t = static_cast<std::size_t>(texel_triangle_[i]);
    const int r = field.rank(i);
    s.rank[t] = s.rank[t] == kNone ? r : std::min(s.rank[t], r);
    if (r == L) {
      sum[t] += std::log10(field.uncertainty(i));
      ++count[t];
    }
  }
  // Gaps filled ring by ring from the values of the previous ring only: the result does not
  // depend on the order of the triangles.
  for (int pass = 0; pass < kFillPasses; ++pass) {
    std::vector<std::size_t> gaps;
    for (std::size_t t = 0; t < T; ++t)
      if (s.rank[t] == kNone) gaps.push_back(t);
    if (gaps.empty()) break;
    std::vector<int> rank = s.rank;
    std::vector<double> gsum = sum;
    std::vector<int> gcount = count;
    for (std::size_t t : gaps)
      for (int u : neighbours_[t]) {
        const auto n = static_cast<std::size_t>(u);
        if (s.rank[n] == kNone) continue;
        rank[t] = rank[t] == kNone ? s.rank[n] : std::min(rank[t], s.rank[n]);
        if (count[n] > 0) {
          gsum[t] += sum[n] / count[n];
          ++gcount[t];
        }
      }
    s.rank = std::move(rank);
    sum = std::move(gsum);
    count = std::move(gcount);
  }
  s.log10_cov.resize(T);
  for (std::size_t t = 0; t < T; ++t) {
    if (s.rank[t] == kNone) s.rank[t] = 0;  // beyond every filled ring: unknown, shown unseen
    s.log10_cov[t] = s.rank[t] == L && count[t] > 0 ? static_cast<float>(sum[t] / count[t])
                                                    : std::numeric_limits<float>::quiet_NaN();
  }
  return s;
}

}  // namespace gonio::daemon
