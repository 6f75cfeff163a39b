#include "gonio/geometry/atlas.h"

#include "charts.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <sstream>

namespace gonio::geometry {

namespace {

Eigen::Vector3d any_perpendicular(const Eigen::Vector3d& n) {
  const Eigen::Vector3d a = std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return n.cross(a).normalized();
}

// Texel centres covered by the triangle (atlas pixel units, y down), with barycentrics. A centre
// on an edge shared by two triangles belongs to exactly one of them (a top-left rule), so
// seamless UVs do not claim texels twice.
template <typename Fn>
void rasterise(Eigen::Vector2d a, Eigen::Vector2d b, Eigen::Vector2d c, int resolution, Fn&& fn) {
  double det = (b.x() - a.x()) * (c.y() - a.y()) - (c.x() - a.x()) * (b.y() - a.y());
  if (std::abs(det) < 1e-12) return;
  bool swapped = false;
  if (det < 0) {  // one orientation for all, so neighbours run along a shared edge oppositely
    std::swap(b, c);
    det = -det;
    swapped = true;
  }
  // An edge p -> q owns the centres on it if it runs up, or exactly right.
  auto owns = [](const Eigen::Vector2d& p, const Eigen::Vector2d& q) {
    const double dy = q.y() - p.y();
    return dy < 0 || (dy == 0 && q.x() > p.x());
  };
  const bool own0 = owns(b, c), own1 = owns(c, a), own2 = owns(a, b);
  const int x0 = std::max(0, static_cast<int>(std::floor(std::min({a.x(), b.x(), c.x()}))));
  const int x1 = std::min(resolution - 1, static_cast<int>(std::ceil(std::max({a.x(), b.x(), c.x()}))));
  const int y0 = std::max(0, static_cast<int>(std::floor(std::min({a.y(), b.y(), c.y()}))));
  const int y1 = std::min(resolution - 1, static_cast<int>(std::ceil(std::max({a.y(), b.y(), c.y()}))));
  constexpr double eps = 1e-12;
  auto inside = [&](double l, bool own) { return l > eps || (l >= -eps && own); };
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) {
      const double px = x + 0.5, py = y + 0.5;
      const double l1 = ((px - a.x()) * (c.y() - a.y()) - (c.x() - a.x()) * (py - a.y())) / det;
      const double l2 = ((b.x() - a.x()) * (py - a.y()) - (px - a.x()) * (b.y() - a.y())) / det;
      const double l0 = 1.0 - l1 - l2;
      if (inside(l0, own0) && inside(l1, own1) && inside(l2, own2)) {
        if (swapped) {
          fn(x, y, l0, l2, l1);
        } else {
          fn(x, y, l0, l1, l2);
        }
      }
    }
}

Texel make_texel(const Mesh& mesh, std::size_t t, double l0, double l1, double l2, int x, int y) {
  const auto& tri = mesh.triangles[t];
  Texel tx;
  tx.position = l0 * mesh.positions[tri[0]] + l1 * mesh.positions[tri[1]] + l2 * mesh.positions[tri[2]];
  tx.normal =
      (l0 * mesh.corner_normals[3 * t] + l1 * mesh.corner_normals[3 * t + 1] + l2 * mesh.corner_normals[3 * t + 2])
          .normalized();
  tx.tangent = any_perpendicular(tx.normal);
  tx.bitangent = tx.normal.cross(tx.tangent);
  tx.x = x;
  tx.y = y;
  tx.triangle = static_cast<int>(t);
  return tx;
}

double triangle_area(const Mesh& mesh, std::size_t t) {
  const auto& tri = mesh.triangles[t];
  return 0.5 * (mesh.positions[tri[1]] - mesh.positions[tri[0]])
                   .cross(mesh.positions[tri[2]] - mesh.positions[tri[0]])
                   .norm();
}

// Lays every triangle onto the atlas (uv: 3 atlas-pixel corners per triangle) and fills the
// texels. Returns the fraction of covered texels claimed by more than one triangle.
double fill(const Mesh& mesh, const std::vector<Eigen::Vector2d>& uv, SurfaceAtlas& atlas) {
  const int R = atlas.resolution;
  atlas.texel_at.assign(static_cast<std::size_t>(R) * R, -1);
  atlas.texels.clear();
  atlas.corner_uv.resize(uv.size());
  for (std::size_t i = 0; i < uv.size(); ++i) atlas.corner_uv[i] = (uv[i] / R).cast<float>();
  std::size_t conflicts = 0;
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const double area3d = triangle_area(mesh, t);
    const Eigen::Vector2d &a = uv[3 * t], &b = uv[3 * t + 1], &c = uv[3 * t + 2];
    const double area2d = 0.5 * std::abs((b - a).x() * (c - a).y() - (c - a).x() * (b - a).y());
    if (!(area2d > 0.0)) continue;
    const std::size_t first = atlas.texels.size();
    rasterise(a, b, c, R, [&](int x, int y, double l0, double l1, double l2) {
      int& slot = atlas.texel_at[static_cast<std::size_t>(y) * R + x];
      if (slot >= 0) {
        ++conflicts;
        return;
      }
      slot = static_cast<int>(atlas.texels.size());
      atlas.texels.push_back(make_texel(mesh, t, l0, l1, l2, x, y));
    });
    // The triangle's area shared among the texel centres it got.
    const std::size_t got = atlas.texels.size() - first;
    for (std::size_t i = first; i < atlas.texels.size(); ++i) atlas.texels[i].area = area3d / double(got);
  }
  return atlas.texels.empty() ? 0.0 : double(conflicts) / double(atlas.texels.size() + conflicts);
}

// One square cell per pair of triangles, its side proportional to the square root of their
// area, packed on shelves. A cell of side c holds the lower triangle (texel centres with
// i + j <= c - 2) and the upper one (i + j >= c); the diagonal between them stays empty.
bool pack_cells(const std::vector<double>& areas, double scale, int R, std::vector<Eigen::Vector2d>* uv,
                const std::vector<int>& order) {
  if (uv) uv->assign(3 * areas.size(), Eigen::Vector2d::Zero());
  int x = 0, y = 0, shelf = 0;
  for (std::size_t k = 0; k < order.size(); k += 2) {
    const int t0 = order[k];
    const int t1 = k + 1 < order.size() ? order[k + 1] : -1;
    const double a = std::max(areas[t0], t1 >= 0 ? areas[t1] : 0.0);
    const int c = std::max(2, static_cast<int>(std::ceil(scale * std::sqrt(2.0 * a))) + 1);
    if (c > R) return false;
    if (x + c > R) {
      x = 0;
      y += shelf;
      shelf = 0;
    }
    if (y + c > R) return false;
    if (uv) {
      const double ox = x, oy = y;
      // Hypotenuses half a texel off the centres, so no centre lies on an edge.
      (*uv)[3 * t0] = {ox, oy};
      (*uv)[3 * t0 + 1] = {ox + c - 0.5, oy};
      (*uv)[3 * t0 + 2] = {ox, oy + c - 0.5};
      if (t1 >= 0) {
        (*uv)[3 * t1] = {ox + c, oy + c};
        (*uv)[3 * t1 + 1] = {ox + 0.5, oy + c};
        (*uv)[3 * t1 + 2] = {ox + c, oy + 0.5};
      }
    }
    x += c;
    shelf = std::max(shelf, c);
  }
  return true;
}

bool generated_layout(const Mesh& mesh, int R, std::vector<Eigen::Vector2d>& uv) {
  const std::size_t T = mesh.triangles.size();
  std::vector<double> areas(T);
  for (std::size_t t = 0; t < T; ++t) areas[t] = triangle_area(mesh, t);
  std::vector<int> order(T);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return areas[a] > areas[b]; });
  if (!pack_cells(areas, 0.0, R, nullptr, order)) return false;
  // Largest scale that still fits.
  double lo = 0.0, hi = 2.0 * R / std::sqrt(mesh.area() + 1e-300);
  while (pack_cells(areas, hi, R, nullptr, order)) hi *= 2.0;
  for (int it = 0; it < 40; ++it) {
    const double mid = 0.5 * (lo + hi);
    (pack_cells(areas, mid, R, nullptr, order) ? lo : hi) = mid;
  }
  return pack_cells(areas, lo, R, &uv, order);
}

// For meshes with too many triangles for one cell each: every texel is one point of an
// area-uniform stratified sampling of the surface (systematic over the triangles' cumulative
// area, an R2 low-discrepancy set inside each), laid out in triangle order.
void sampled_layout(const Mesh& mesh, SurfaceAtlas& atlas) {
  const int R = atlas.resolution;
  const std::size_t n = static_cast<std::size_t>(R) * R;
  atlas.texel_at.assign(n, -1);
  atlas.texels.clear();
  atlas.corner_uv.assign(3 * mesh.triangles.size(), Eigen::Vector2f::Zero());
  double total = 0.0;
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) total += triangle_area(mesh, t);
  double cumulative = 0.0;
  std::size_t taken = 0;
  for (std::size_t t = 0; t < mesh.triangles.size() && taken < n; ++t) {
    cumulative += triangle_area(mesh, t);
    const std::size_t upto = std::min(n, static_cast<std::size_t>(std::floor(cumulative / total * n + 0.5)));
    for (std::size_t j = 0; taken < upto; ++j, ++taken) {
      double r1 = std::fmod(0.5 + j * 0.7548776662466927, 1.0);
      double r2 = std::fmod(0.5 + j * 0.5698402909980532, 1.0);
      if (r1 + r2 > 1.0) {
        r1 = 1.0 - r1;
        r2 = 1.0 - r2;
      }
      const int x = static_cast<int>(taken % R), y = static_cast<int>(taken / R);
      atlas.texel_at[taken] = static_cast<int>(atlas.texels.size());
      atlas.texels.push_back(make_texel(mesh, t, 1.0 - r1 - r2, r1, r2, x, y));
      atlas.texels.back().area = total / double(n);
      if (j == 0)
        for (int c = 0; c < 3; ++c) atlas.corner_uv[3 * t + c] = Eigen::Vector2f((x + 0.5f) / R, (y + 0.5f) / R);
    }
  }
}

// How well an atlas made from the mesh's UVs samples the surface.
struct UvQuality {
  double overlap = 0.0;    // fraction of covered texels claimed twice
  double unsampled = 0.0;  // fraction of the surface area in triangles without a texel
  double spread = 1.0;     // 90th / 10th percentile of the area a texel stands for
};

UvQuality measure(const Mesh& mesh, const SurfaceAtlas& atlas, double overlap) {
  UvQuality q;
  q.overlap = overlap;
  std::vector<char> sampled(mesh.triangles.size(), 0);
  for (const auto& t : atlas.texels) sampled[t.triangle] = 1;
  double total = 0.0, missing = 0.0;
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const double a = triangle_area(mesh, t);
    total += a;
    if (!sampled[t]) missing += a;
  }
  q.unsampled = total > 0 ? missing / total : 1.0;
  if (!atlas.texels.empty()) {
    std::vector<double> areas;
    for (const auto& t : atlas.texels) areas.push_back(t.area);
    const std::size_t lo = areas.size() / 10, hi = areas.size() - 1 - areas.size() / 10;
    std::nth_element(areas.begin(), areas.begin() + lo, areas.end());
    const double a_lo = areas[lo];
    std::nth_element(areas.begin(), areas.begin() + hi, areas.end());
    q.spread = areas[hi] / a_lo;
  }
  return q;
}

// Interleaves the bits of three 10-bit coordinates.
std::uint32_t morton(std::uint32_t x, std::uint32_t y, std::uint32_t z) {
  std::uint32_t m = 0;
  for (int b = 0; b < 10; ++b)
    m |= ((x >> b) & 1u) << (3 * b) | ((y >> b) & 1u) << (3 * b + 1) | ((z >> b) & 1u) << (3 * b + 2);
  return m;
}

// Orders the texels along a space-filling curve through their positions, so that consecutive
// texels lie close on the surface: a view then sees or misses them in runs, which keeps the
// evaluators' per-word loops (64 or 32 texels) balanced and their memory access local.
void order_spatially(SurfaceAtlas& atlas) {
  Eigen::Vector3d lo = atlas.texels[0].position, hi = lo;
  for (const auto& t : atlas.texels) {
    lo = lo.cwiseMin(t.position);
    hi = hi.cwiseMax(t.position);
  }
  const Eigen::Vector3d span = (hi - lo).cwiseMax(Eigen::Vector3d::Constant(1e-12));
  std::vector<std::pair<std::uint32_t, std::size_t>> keys(atlas.texels.size());
  for (std::size_t i = 0; i < keys.size(); ++i) {
    const Eigen::Vector3d q = (atlas.texels[i].position - lo).cwiseQuotient(span) * 1023.0;
    keys[i] = {
        morton(static_cast<std::uint32_t>(q.x()), static_cast<std::uint32_t>(q.y()), static_cast<std::uint32_t>(q.z())),
        i};
  }
  std::stable_sort(keys.begin(), keys.end());
  std::vector<Texel> sorted;
  sorted.reserve(keys.size());
  for (const auto& [key, i] : keys) sorted.push_back(atlas.texels[i]);
  atlas.texels = std::move(sorted);
  for (std::size_t i = 0; i < atlas.texels.size(); ++i)
    atlas.texel_at[static_cast<std::size_t>(atlas.texels[i].y) * atlas.resolution + atlas.texels[i].x] =
        static_cast<int>(i);
}

std::string percent(double f) {
  std::ostringstream s;
  s << std::round(f * 1000) / 10 << "%";
  return s.str();
}

}  // namespace

std::string AtlasOptions::validate() const {
  if (resolution < 8 || resolution > 2048) return "the atlas resolution must lie in [8, 2048]";
  if (!(max_uv_overlap >= 0.0 && max_uv_overlap <= 1.0)) return "max_uv_overlap must lie in [0, 1]";
  return {};
}

double SurfaceAtlas::area() const {
  double a = 0.0;
  for (const auto& t : texels) a += t.area;
  return a;
}

SurfaceAtlas build_atlas(const Mesh& mesh, const AtlasOptions& options) {
  if (auto why = options.validate(); !why.empty()) throw MeshError(why);
  SurfaceAtlas atlas;
  atlas.resolution = options.resolution;
  const int R = options.resolution;
  std::string why_not_uvs;

  if (options.uv != UvSource::generated) {
    if (!mesh.has_uvs()) {
      why_not_uvs = "the mesh has no UVs";
    } else if (!std::all_of(mesh.corner_uvs.begin(), mesh.corner_uvs.end(), [](const Eigen::Vector2d& t) {
                 return t.x() >= -1e-6 && t.x() <= 1 + 1e-6 && t.y() >= -1e-6 && t.y() <= 1 + 1e-6;
               })) {
      why_not_uvs = "the mesh's UVs leave [0,1] (tiled or wrapped)";
    } else {
      // As given first; then with mirrored halves (the common reason for overlapping UVs:
      // both sides of a symmetric object share the texture) laid side by side, each squeezed
      // to half the width, told apart by the winding of their UV triangles.
      for (const bool split_mirrored : {false, true}) {
        std::vector<Eigen::Vector2d> uv(mesh.corner_uvs.size());
        for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
          const Eigen::Vector2d* c = &mesh.corner_uvs[3 * t];
          const double winding = (c[1] - c[0]).x() * (c[2] - c[0]).y() - (c[2] - c[0]).x() * (c[1] - c[0]).y();
          for (int k = 0; k < 3; ++k) {
            double u = c[k].x();
            if (split_mirrored) u = 0.5 * u + (winding < 0 ? 0.5 : 0.0);
            uv[3 * t + k] = {u * R, (1.0 - c[k].y()) * R};  // v up in UV space, y down in the image
          }
        }
        const UvQuality q = measure(mesh, atlas, fill(mesh, uv, atlas));
        const std::string layout = split_mirrored ? "mesh UVs, mirrored halves side by side" : "mesh UVs";
        if (q.overlap > options.max_uv_overlap || atlas.texels.empty()) {
          why_not_uvs = "the mesh's UVs overlap on " + percent(q.overlap) + " of texels";
          continue;
        }
        // Texture atlases give detail where an artist wanted it; the planner needs the surface
        // sampled evenly, so uneven UVs are used only when asked for.
        std::ostringstream uneven;
        if (q.unsampled > options.max_unsampled_area) uneven << percent(q.unsampled) << " of the surface gets no texel";
        if (q.spread > options.max_texel_area_spread)
          uneven << (uneven.tellp() > 0 ? ", " : "") << "texel areas differ " << std::round(q.spread)
                 << "x between the 10th and 90th percentile";
        if (uneven.tellp() == 0) {
          atlas.source = layout;
          order_spatially(atlas);
          return atlas;
        }
        if (options.uv == UvSource::mesh) {
          atlas.source = layout + " (uneven: " + uneven.str() + ")";
          order_spatially(atlas);
          return atlas;
        }
        why_not_uvs = "the mesh's UVs sample it unevenly: " + uneven.str();
        break;
      }
    }
    if (options.uv == UvSource::mesh) throw MeshError("cannot use the mesh's UVs: " + why_not_uvs);
  }

  std::vector<Eigen::Vector2d> uv;
  std::string layout = "generated";
  std::string why_not_charts;
  const bool charted = options.charts && [&] {
    try {
      const ChartLayout c = chart_layout(mesh, R);
      fill(mesh, c.uv, atlas);
      layout = "charts (" + std::to_string(c.charts) + ", CGAL's LSCM)";
      return true;
    } catch (const MeshError& e) {  // too many charts for the atlas: the layouts below still fit
      why_not_charts = e.what();
      return false;
    }
  }();
  if (!charted) {
    if (generated_layout(mesh, R, uv)) {
      fill(mesh, uv, atlas);
    } else {
      sampled_layout(mesh, atlas);
      layout = "generated, sampled (more triangles than cells)";
    }
  }
  if (!why_not_charts.empty()) layout += " (" + why_not_charts + ")";
  atlas.source = why_not_uvs.empty() ? layout : layout + "; " + why_not_uvs;
  if (atlas.texels.empty()) throw MeshError("the atlas has no valid texel");
  order_spatially(atlas);
  return atlas;
}

}  // namespace gonio::geometry
