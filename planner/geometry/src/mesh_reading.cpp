#include "mesh_reading.h"

namespace gonio::geometry::detail {

// Drops triangles with (numerically) zero area, then those repeating an earlier triangle's
// corner positions in the same cyclic order (the opposite order is the other side of a sheet
// and stays), with their corner data; counts both.
namespace {

void drop_degenerate_and_duplicate(Mesh& m) {
  const double scale = [&] {
    Eigen::Vector3d lo = m.positions[0], hi = m.positions[0];
    for (const auto& p : m.positions) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    return (hi - lo).squaredNorm();
  }();
  // Vertices at one position share one id, so duplicates are found whatever their indices.
  const std::vector<int> position_id = first_equal(
      m.positions.size(), [&](std::size_t v) { return position_hash(m.positions[v]); },
      [&](std::size_t a, std::size_t b) { return m.positions[a] == m.positions[b]; });
  std::vector<std::array<int, 3>> keys;  // of the triangles with an area, smallest id first
  std::vector<std::uint32_t> kept;
  keys.reserve(m.triangles.size());
  kept.reserve(m.triangles.size());
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    const auto& tri = m.triangles[t];
    const Eigen::Vector3d n =
        (m.positions[tri[1]] - m.positions[tri[0]]).cross(m.positions[tri[2]] - m.positions[tri[0]]);
    if (!(n.norm() > 1e-14 * scale)) {
      ++m.degenerate_triangles;
      continue;
    }
    std::array<int, 3> key{position_id[tri[0]], position_id[tri[1]], position_id[tri[2]]};
    std::rotate(key.begin(), std::min_element(key.begin(), key.end()), key.end());
    keys.push_back(key);
    kept.push_back(static_cast<std::uint32_t>(t));
  }
  const std::vector<int> first = first_equal(
      keys.size(),
      [&](std::size_t i) {
        return mix(
            mix(static_cast<std::uint32_t>(keys[i][0]) | std::uint64_t(static_cast<std::uint32_t>(keys[i][1])) << 32) ^
            static_cast<std::uint32_t>(keys[i][2]));
      },
      [&](std::size_t a, std::size_t b) { return keys[a] == keys[b]; });
  std::vector<std::array<int, 3>> tris;
  std::vector<Eigen::Vector2d> uvs;
  tris.reserve(keys.size());
  for (std::size_t i = 0; i < keys.size(); ++i) {
    if (first[i] != static_cast<int>(i)) {
      ++m.duplicate_triangles;
      continue;
    }
    const std::size_t t = kept[i];
    tris.push_back(m.triangles[t]);
    if (m.has_uvs())
      for (int c = 0; c < 3; ++c) uvs.push_back(m.corner_uvs[3 * t + c]);
  }
  m.triangles = std::move(tris);
  m.corner_uvs = std::move(uvs);
}

}  // namespace

Mesh finish(Builder&& b, const Source& src) {
  Mesh m = std::move(b.mesh);
  if (m.triangles.empty()) src.fail("the file has no faces");
  drop_degenerate_and_duplicate(m);
  // Texture coordinates that are all alike or not finite are no texture coordinates.
  if (m.has_uvs() && (std::all_of(m.corner_uvs.begin(), m.corner_uvs.end(),
                                  [&](const Eigen::Vector2d& uv) { return uv == m.corner_uvs[0]; }) ||
                      !std::all_of(m.corner_uvs.begin(), m.corner_uvs.end(),
                                   [](const Eigen::Vector2d& uv) { return uv.allFinite(); })))
    m.corner_uvs.clear();
  if (m.triangles.empty()) src.fail("every triangle has zero area");
  compute_corner_normals(m, kCreaseAngle);
  return m;
}

void check_room(const Source& src, double need, std::size_t have, std::uint64_t vertices, std::uint64_t faces) {
  if (need <= static_cast<double>(have)) return;
  const std::string declared = "the header declares " + plural(vertices, "vertex") + " and " + plural(faces, "face");
  if (have == 0) src.fail(declared + ", but the file ends after its header");
  char bytes[64];
  std::snprintf(bytes, sizeof bytes, "%.0f", need);  // may exceed any integer type
  src.fail(declared + ", which take at least " + bytes + " bytes, but only " + std::to_string(have) +
           " follow the header");
}

void check_index_range(const Source& src, std::uint64_t vertices) {
  if (vertices > static_cast<std::uint64_t>(std::numeric_limits<int>::max()))
    src.fail("the header declares " + std::to_string(vertices) + " vertices, more than gonio can index");
}

}  // namespace gonio::geometry::detail
