#include "charts.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <deque>
#include <numeric>
#include <unordered_map>

#include <CGAL/Polygon_mesh_processing/border.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_parameterization/LSCM_parameterizer_3.h>
#include <CGAL/Surface_mesh_parameterization/parameterize.h>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

namespace gonio::geometry {

namespace {

using Kernel = CGAL::Simple_cartesian<double>;
using SurfaceMesh = CGAL::Surface_mesh<Kernel::Point_3>;
namespace SMP = CGAL::Surface_mesh_parameterization;
namespace PMP = CGAL::Polygon_mesh_processing;

// A triangle's normal must stay within this angle of its chart's mean normal: charts stay close
// to flat, so the conformal map distorts areas little.
const double kChartCos = std::cos(50.0 * 3.14159265358979323846 / 180.0);

// Triangles joined across their edges, corners welded by position (a mesh's vertices may be
// split where its normals or UVs were).
struct Topology {
  std::vector<int> vertex;                 // per corner
  std::vector<std::array<int, 3>> across;  // per triangle and edge k (corner k to k+1): the neighbour, or -1
  std::vector<Eigen::Vector3d> normal;     // per triangle
  std::vector<double> area;                // per triangle
};

Topology connect(const Mesh& mesh) {
  const std::size_t T = mesh.triangles.size();
  Topology g;
  g.vertex.resize(3 * T);
  g.across.assign(T, {-1, -1, -1});
  g.normal.resize(T);
  g.area.resize(T);
  struct Hash {
    std::size_t operator()(const Eigen::Vector3d& p) const {
      std::uint64_t h = 1469598103934665603ull, b;
      for (int k = 0; k < 3; ++k) {
        const double v = p[k] == 0.0 ? 0.0 : p[k];  // -0 and 0 alike
        std::memcpy(&b, &v, sizeof b);
        h = (h ^ b) * 1099511628211ull;
      }
      return static_cast<std::size_t>(h);
    }
  };
  std::unordered_map<Eigen::Vector3d, int, Hash> welded;
  for (std::size_t t = 0; t < T; ++t) {
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d& p = mesh.positions[static_cast<std::size_t>(mesh.triangles[t][k])];
      g.vertex[3 * t + k] = welded.emplace(p, static_cast<int>(welded.size())).first->second;
    }
    const auto& tri = mesh.triangles[t];
    const Eigen::Vector3d n =
        (mesh.positions[tri[1]] - mesh.positions[tri[0]]).cross(mesh.positions[tri[2]] - mesh.positions[tri[0]]);
    g.area[t] = 0.5 * n.norm();
    g.normal[t] = g.area[t] > 0 ? Eigen::Vector3d(n.normalized()) : Eigen::Vector3d::Zero();
  }
  // An edge joins two triangles only where exactly two share it: more make it a border.
  std::unordered_map<std::uint64_t, std::vector<std::pair<int, int>>> edges;
  for (std::size_t t = 0; t < T; ++t)
    for (int k = 0; k < 3; ++k) {
      const auto a = static_cast<std::uint64_t>(g.vertex[3 * t + k]),
                 b = static_cast<std::uint64_t>(g.vertex[3 * t + (k + 1) % 3]);
      if (a != b) edges[std::min(a, b) << 32 | std::max(a, b)].emplace_back(static_cast<int>(t), k);
    }
  for (const auto& [key, sides] : edges)
    if (sides.size() == 2) {
      g.across[static_cast<std::size_t>(sides[0].first)][static_cast<std::size_t>(sides[0].second)] = sides[1].first;
      g.across[static_cast<std::size_t>(sides[1].first)][static_cast<std::size_t>(sides[1].second)] = sides[0].first;
    }
  return g;
}

// Region growing from each unassigned triangle in turn: neighbours join while their normal
// stays within kChartCos of the chart's area-weighted mean.
std::vector<std::vector<int>> grow_charts(const Topology& g) {
  const std::size_t T = g.area.size();
  std::vector<int> chart(T, -1);
  std::vector<std::vector<int>> charts;
  for (std::size_t seed = 0; seed < T; ++seed) {
    if (chart[seed] >= 0 || !(g.area[seed] > 0)) continue;
    const int id = static_cast<int>(charts.size());
    charts.push_back({static_cast<int>(seed)});
    chart[seed] = id;
    Eigen::Vector3d mean = g.normal[seed] * g.area[seed];
    std::deque<int> queue{static_cast<int>(seed)};
    while (!queue.empty()) {
      const int t = queue.front();
      queue.pop_front();
      for (int n : g.across[static_cast<std::size_t>(t)]) {
        if (n < 0 || chart[static_cast<std::size_t>(n)] >= 0 || !(g.area[static_cast<std::size_t>(n)] > 0)) continue;
        if (g.normal[static_cast<std::size_t>(n)].dot(mean.normalized()) < kChartCos) continue;
        chart[static_cast<std::size_t>(n)] = id;
        mean += g.normal[static_cast<std::size_t>(n)] * g.area[static_cast<std::size_t>(n)];
        charts.back().push_back(n);
        queue.push_back(n);
      }
    }
  }
  return charts;
}

// The chart's triangles split in two across its centroids' widest direction, each half as its
// connected pieces.
std::vector<std::vector<int>> bisect(const Mesh& mesh, const Topology& g, const std::vector<int>& tris) {
  std::vector<Eigen::Vector3d> c(tris.size());
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (std::size_t j = 0; j < tris.size(); ++j) {
    const auto& tri = mesh.triangles[static_cast<std::size_t>(tris[j])];
    c[j] = (mesh.positions[tri[0]] + mesh.positions[tri[1]] + mesh.positions[tri[2]]) / 3.0;
    mean += c[j];
  }
  mean /= double(tris.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : c) cov += (p - mean) * (p - mean).transpose();
  const Eigen::Vector3d axis = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov).eigenvectors().col(2);
  std::unordered_map<int, int> side;
  std::vector<double> along(tris.size());
  for (std::size_t j = 0; j < tris.size(); ++j) along[j] = (c[j] - mean).dot(axis);
  // The median, so that both halves hold triangles even when the centroids coincide.
  std::vector<std::size_t> order(tris.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return along[a] < along[b]; });
  for (std::size_t r = 0; r < order.size(); ++r) side[tris[order[r]]] = r < order.size() / 2 ? 0 : 1;
  std::vector<std::vector<int>> pieces;
  std::unordered_map<int, bool> taken;
  for (int seed : tris) {
    if (taken[seed]) continue;
    pieces.push_back({seed});
    taken[seed] = true;
    for (std::size_t q = 0; q < pieces.back().size(); ++q)
      for (int n : g.across[static_cast<std::size_t>(pieces.back()[q])]) {
        auto s = side.find(n);
        if (n < 0 || s == side.end() || s->second != side[seed] || taken[n]) continue;
        taken[n] = true;
        pieces.back().push_back(n);
      }
  }
  return pieces;
}

// Whether the flattened chart's border crosses itself (the map then overlaps the chart onto
// itself though no triangle is folded). Every pair of border edges not sharing a vertex.
bool simple_border(const SurfaceMesh& sm,
                   const SurfaceMesh::Property_map<SurfaceMesh::Vertex_index, Kernel::Point_2>& map) {
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> edges;
  std::vector<std::pair<SurfaceMesh::Vertex_index, SurfaceMesh::Vertex_index>> ends;
  for (auto h : sm.halfedges())
    if (sm.is_border(h)) {
      const auto a = sm.source(h), b = sm.target(h);
      edges.push_back({{map[a].x(), map[a].y()}, {map[b].x(), map[b].y()}});
      ends.push_back({a, b});
    }
  auto cross = [](const Eigen::Vector2d& o, const Eigen::Vector2d& p, const Eigen::Vector2d& q) {
    return (p - o).x() * (q - o).y() - (p - o).y() * (q - o).x();
  };
  for (std::size_t i = 0; i < edges.size(); ++i) {
    const auto& [p1, p2] = edges[i];
    const Eigen::Vector2d lo = p1.cwiseMin(p2), hi = p1.cwiseMax(p2);
    for (std::size_t j = i + 1; j < edges.size(); ++j) {
      if (ends[i].first == ends[j].first || ends[i].first == ends[j].second || ends[i].second == ends[j].first ||
          ends[i].second == ends[j].second)
        continue;
      const auto& [q1, q2] = edges[j];
      if ((q1.cwiseMax(q2).array() < lo.array()).any() || (q1.cwiseMin(q2).array() > hi.array()).any()) continue;
      const double d1 = cross(p1, p2, q1), d2 = cross(p1, p2, q2), d3 = cross(q1, q2, p1), d4 = cross(q1, q2, p2);
      if (((d1 > 0) != (d2 > 0)) && ((d3 > 0) != (d4 > 0))) return false;
    }
  }
  return true;
}

// The chart flattened (uv: 3 per triangle, in tris' order), at its true area. False where the
// chart is not a disc or the map folds a triangle over.
bool flatten(const Mesh& mesh, const Topology& g, const std::vector<int>& tris, std::vector<Eigen::Vector2d>& uv) {
  uv.assign(3 * tris.size(), Eigen::Vector2d::Zero());
  if (tris.size() == 1) {
    const auto& tri = mesh.triangles[static_cast<std::size_t>(tris[0])];
    const Eigen::Vector3d e1 = mesh.positions[tri[1]] - mesh.positions[tri[0]],
                          e2 = mesh.positions[tri[2]] - mesh.positions[tri[0]];
    const Eigen::Vector3d x = e1.normalized();
    uv[1] = {e1.norm(), 0.0};
    uv[2] = {e2.dot(x), e1.cross(e2).norm() / e1.norm()};
    return true;
  }
  SurfaceMesh sm;
  std::unordered_map<int, SurfaceMesh::Vertex_index> local;
  std::vector<std::array<SurfaceMesh::Vertex_index, 3>> corners(tris.size());
  for (std::size_t j = 0; j < tris.size(); ++j) {
    const auto t = static_cast<std::size_t>(tris[j]);
    for (int k = 0; k < 3; ++k) {
      const int v = g.vertex[3 * t + k];
      auto it = local.find(v);
      if (it == local.end()) {
        const Eigen::Vector3d& p = mesh.positions[static_cast<std::size_t>(mesh.triangles[t][k])];
        it = local.emplace(v, sm.add_vertex(Kernel::Point_3(p.x(), p.y(), p.z()))).first;
      }
      corners[j][static_cast<std::size_t>(k)] = it->second;
    }
    if (sm.add_face(corners[j][0], corners[j][1], corners[j][2]) == SurfaceMesh::null_face()) return false;
  }
  const long euler = static_cast<long>(sm.number_of_vertices()) - static_cast<long>(sm.number_of_edges()) +
                     static_cast<long>(sm.number_of_faces());
  std::vector<SurfaceMesh::Halfedge_index> borders;
  PMP::extract_boundary_cycles(sm, std::back_inserter(borders));
  if (euler != 1 || borders.size() != 1) return false;
  auto map = sm.add_property_map<SurfaceMesh::Vertex_index, Kernel::Point_2>("v:uv").first;
  if (SMP::parameterize(sm, SMP::LSCM_parameterizer_3<SurfaceMesh>(), borders[0], map) != SMP::OK) return false;
  double area2d = 0, area3d = 0;
  for (std::size_t j = 0; j < tris.size(); ++j) {
    for (int k = 0; k < 3; ++k) {
      const Kernel::Point_2& p = map[corners[j][static_cast<std::size_t>(k)]];
      uv[3 * j + k] = {p.x(), p.y()};
    }
    const Eigen::Vector2d a = uv[3 * j + 1] - uv[3 * j], b = uv[3 * j + 2] - uv[3 * j];
    const double signed_area = 0.5 * (a.x() * b.y() - a.y() * b.x());
    if (!(signed_area > 0) || !std::isfinite(signed_area)) return false;  // folded over, or degenerate
    area2d += signed_area;
    area3d += g.area[static_cast<std::size_t>(tris[j])];
  }
  if (!simple_border(sm, map)) return false;  // folded over globally
  const double s = std::sqrt(area3d / area2d);
  for (auto& p : uv) p *= s;
  return true;
}

struct Chart {
  std::vector<int> tris;
  std::vector<Eigen::Vector2d> uv;  // 3 per triangle, from (0, 0): its bounding box's corner
  Eigen::Vector2d size;
};

// Turns the chart to lie along its principal axes and moves it to the origin: boxes pack tighter.
void align(Chart& c) {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& p : c.uv) mean += p;
  mean /= double(c.uv.size());
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (const auto& p : c.uv) cov += (p - mean) * (p - mean).transpose();
  // The major axis along x: a flat box, which the packing may still turn.
  const Eigen::Matrix2d axes = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(cov).eigenvectors();  // ascending
  Eigen::Matrix2d r;
  r << axes.col(1).transpose(), axes.col(0).transpose();
  if (r.determinant() < 0) r.row(1) *= -1.0;  // a rotation, not a mirror: windings keep
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(INFINITY), hi = -lo;
  for (auto& p : c.uv) {
    p = r * (p - mean);
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  for (auto& p : c.uv) p -= lo;
  c.size = hi - lo;
}

// A chart's place on the atlas: the corner of its cell (the gutter, then the chart) and whether
// it is turned a quarter.
struct Placement {
  Eigen::Vector2i origin = Eigen::Vector2i::Zero();
  bool turned = false;
};

// Skyline packing at `scale` atlas pixels per unit length, charts in order, `gutter` texels
// apart: each chart, as it is or turned a quarter, where its top ends lowest (then leftmost),
// resting on the charts below. The places, or false where they do not fit.
bool pack(const std::vector<Chart>& charts, const std::vector<std::size_t>& order, double scale, int R, int gutter,
          std::vector<Placement>* places) {
  if (places) places->assign(charts.size(), Placement{});
  struct Segment {
    int x, width, y;
  };
  std::vector<Segment> skyline{{0, R, 0}};
  for (std::size_t i : order) {
    // A cell: the gutter, then the chart (its texel centres half a texel in from its box).
    const int w0 = gutter + static_cast<int>(std::ceil(scale * charts[i].size.x())) + 1;
    const int h0 = gutter + static_cast<int>(std::ceil(scale * charts[i].size.y())) + 1;
    int best_top = R + 1, best_x = 0, best_w = 0, best_h = 0;
    bool best_turned = false;
    for (bool turned : {false, true}) {
      const int w = turned ? h0 : w0, h = turned ? w0 : h0;
      if (w > R || h > R) continue;
      for (std::size_t k = 0; k < skyline.size(); ++k) {
        const int x = skyline[k].x;
        if (x + w > R) break;
        int y = 0;
        for (std::size_t m = k; m < skyline.size() && skyline[m].x < x + w; ++m) y = std::max(y, skyline[m].y);
        if (y + h < best_top || (y + h == best_top && x < best_x)) {
          best_top = y + h;
          best_x = x;
          best_w = w;
          best_h = h;
          best_turned = turned;
        }
      }
    }
    if (best_top > R) return false;
    if (places) (*places)[i] = {{best_x + gutter, best_top - best_h + gutter}, best_turned};
    // The skyline under [best_x, best_x + best_w) rises to the chart's top.
    std::vector<Segment> next;
    for (const Segment& s : skyline) {
      const int a = s.x, b = s.x + s.width;
      if (b <= best_x || a >= best_x + best_w) {
        next.push_back(s);
        continue;
      }
      if (a < best_x) next.push_back({a, best_x - a, s.y});
      if (a <= best_x) next.push_back({best_x, best_w, best_top});
      if (b > best_x + best_w) next.push_back({best_x + best_w, b - best_x - best_w, s.y});
    }
    skyline.clear();
    for (const Segment& s : next)
      if (!skyline.empty() && skyline.back().y == s.y)
        skyline.back().width += s.width;
      else
        skyline.push_back(s);
  }
  return true;
}

}  // namespace

ChartLayout chart_layout(const Mesh& mesh, int R, int gutter) {
  const Topology g = connect(mesh);
  std::vector<Chart> charts;
  std::deque<std::vector<int>> work;
  for (auto& c : grow_charts(g)) work.push_back(std::move(c));
  while (!work.empty()) {
    Chart c;
    c.tris = std::move(work.front());
    work.pop_front();
    if (flatten(mesh, g, c.tris, c.uv)) {
      align(c);
      charts.push_back(std::move(c));
    } else {
      for (auto& piece : bisect(mesh, g, c.tris)) work.push_back(std::move(piece));
    }
  }
  std::vector<std::size_t> order(charts.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return charts[a].size.maxCoeff() > charts[b].size.maxCoeff(); });
  // At any scale above 0 a cell is at least a texel wider than at 0: the least that can fit.
  constexpr double kLeast = 1e-9;
  if (!pack(charts, order, kLeast, R, gutter, nullptr))
    throw MeshError("a chart atlas of " + std::to_string(charts.size()) + " charts does not fit " + std::to_string(R) +
                    "^2 texels");
  // The largest scale that still fits (feasibility is not quite monotone in the scale: this is a
  // scale that fits, near the largest).
  double area = 0;
  for (double a : g.area) area += a;
  double lo = kLeast, hi = 2.0 * R / std::sqrt(area + 1e-300);
  while (pack(charts, order, hi, R, gutter, nullptr)) hi *= 2.0;
  for (int it = 0; it < 40; ++it) {
    const double mid = 0.5 * (lo + hi);
    (pack(charts, order, mid, R, gutter, nullptr) ? lo : hi) = mid;
  }
  std::vector<Placement> places;
  pack(charts, order, lo, R, gutter, &places);
  ChartLayout out;
  out.charts = charts.size();
  out.uv.assign(3 * mesh.triangles.size(), Eigen::Vector2d::Zero());  // triangles of no area: no texel
  for (std::size_t i = 0; i < charts.size(); ++i)
    for (std::size_t j = 0; j < charts[i].tris.size(); ++j)
      for (int k = 0; k < 3; ++k) {
        // A quarter turn (u, v) -> (height - v, u) keeps the box's corner at 0 and the winding.
        const Eigen::Vector2d& p = charts[i].uv[3 * j + k];
        const Eigen::Vector2d q = places[i].turned ? Eigen::Vector2d(charts[i].size.y() - p.y(), p.x()) : p;
        out.uv[3 * static_cast<std::size_t>(charts[i].tris[j]) + k] =
            places[i].origin.cast<double>() + Eigen::Vector2d::Constant(0.5) + lo * q;
      }
  return out;
}

}  // namespace gonio::geometry
