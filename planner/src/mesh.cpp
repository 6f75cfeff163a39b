#include "gonio/planner/mesh.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <numbers>

// OpenMesh wants its IO header before the kernel.
#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/System/omstream.hh>

namespace gonio::planner {

namespace {

struct DoubleTraits : OpenMesh::DefaultTraits {
  using Point = OpenMesh::Vec3d;
  using Normal = OpenMesh::Vec3d;
  using TexCoord2D = OpenMesh::Vec2d;
};
using OpenTriMesh = OpenMesh::TriMesh_ArrayKernelT<DoubleTraits>;

constexpr double kCreaseAngle = 60.0 * std::numbers::pi / 180.0;

std::string lower_extension(const std::filesystem::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

// Drops triangles with (numerically) zero area and unused corner data alongside.
void drop_degenerate(Mesh& m) {
  std::vector<std::array<int, 3>> tris;
  std::vector<Eigen::Vector2d> uvs;
  const double scale = [&] {
    Eigen::Vector3d lo = m.positions[0], hi = m.positions[0];
    for (const auto& p : m.positions) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    return (hi - lo).squaredNorm();
  }();
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    const auto& tri = m.triangles[t];
    const Eigen::Vector3d n = (m.positions[tri[1]] - m.positions[tri[0]])
                                  .cross(m.positions[tri[2]] - m.positions[tri[0]]);
    if (!(n.norm() > 1e-14 * scale)) continue;
    tris.push_back(tri);
    if (m.has_uvs())
      for (int c = 0; c < 3; ++c) uvs.push_back(m.corner_uvs[3 * t + c]);
  }
  m.triangles = std::move(tris);
  m.corner_uvs = std::move(uvs);
}

}  // namespace

double Mesh::area() const {
  double a = 0.0;
  for (const auto& t : triangles)
    a += 0.5 * (positions[t[1]] - positions[t[0]]).cross(positions[t[2]] - positions[t[0]]).norm();
  return a;
}

Mesh load_mesh(const std::filesystem::path& path) {
  const std::string name = "mesh '" + path.string() + "'";
  const std::string ext = lower_extension(path);
  if (ext != ".obj" && ext != ".ply" && ext != ".off" && ext != ".stl")
    throw MeshError(name + ": unsupported format '" + ext + "' (use OBJ, PLY, OFF or STL)");
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec))
    throw MeshError(name + ": no such file");
  if (!std::ifstream(path).good()) throw MeshError(name + ": cannot be opened for reading");
  if (std::filesystem::file_size(path, ec) == 0) throw MeshError(name + ": the file is empty");

  OpenTriMesh om;
  om.request_halfedge_texcoords2D();
  om.request_vertex_texcoords2D();
  OpenMesh::IO::Options opt;
  opt += OpenMesh::IO::Options::FaceTexCoord;
  opt += OpenMesh::IO::Options::VertexTexCoord;
  // OpenMesh reports problems on its own stream; gonio reports them as one clear error.
  omerr().disable();
  omlog().disable();
  const bool ok = OpenMesh::IO::read_mesh(om, path.string(), opt);
  omerr().enable();
  omlog().enable();
  if (!ok) throw MeshError(name + ": not a readable " + ext.substr(1) + " mesh");
  if (om.n_faces() == 0)
    throw MeshError(name + ": no faces could be read (malformed vertex or face lines?)");

  Mesh m;
  m.positions.reserve(om.n_vertices());
  for (auto v : om.vertices()) {
    const auto& p = om.point(v);
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
      throw MeshError(name + ": vertex " + std::to_string(v.idx()) + " has a non-finite coordinate");
    m.positions.emplace_back(p[0], p[1], p[2]);
  }
  // STL has no texture coordinates, whatever the reader's options say.
  const bool face_uv = ext != ".stl" && opt.check(OpenMesh::IO::Options::FaceTexCoord);
  const bool vertex_uv = ext != ".stl" && opt.check(OpenMesh::IO::Options::VertexTexCoord);
  for (auto f : om.faces()) {
    std::array<int, 3> tri{};
    int c = 0;
    for (auto h : om.fh_range(f)) {
      if (c == 3) break;
      const auto v = om.to_vertex_handle(h);
      tri[c++] = v.idx();
      if (face_uv) {
        const auto& uv = om.texcoord2D(h);
        m.corner_uvs.emplace_back(uv[0], uv[1]);
      } else if (vertex_uv) {
        const auto& uv = om.texcoord2D(v);
        m.corner_uvs.emplace_back(uv[0], uv[1]);
      }
    }
    m.triangles.push_back(tri);
  }
  drop_degenerate(m);
  // Texture coordinates that are all alike or not finite are no texture coordinates.
  if (m.has_uvs() && (std::all_of(m.corner_uvs.begin(), m.corner_uvs.end(),
                                  [&](const Eigen::Vector2d& uv) { return uv == m.corner_uvs[0]; }) ||
                      !std::all_of(m.corner_uvs.begin(), m.corner_uvs.end(),
                                   [](const Eigen::Vector2d& uv) { return uv.allFinite(); })))
    m.corner_uvs.clear();
  if (m.triangles.empty()) throw MeshError(name + ": every triangle has zero area");
  compute_corner_normals(m, kCreaseAngle);
  return m;
}

void compute_corner_normals(Mesh& m, double crease_angle) {
  const std::size_t T = m.triangles.size();
  std::vector<Eigen::Vector3d> face_normal(T), weighted(T);
  for (std::size_t t = 0; t < T; ++t) {
    const auto& tri = m.triangles[t];
    const Eigen::Vector3d n = (m.positions[tri[1]] - m.positions[tri[0]])
                                  .cross(m.positions[tri[2]] - m.positions[tri[0]]);
    weighted[t] = n;  // |n| = twice the area: area weighting
    face_normal[t] = n.normalized();
  }
  std::vector<std::vector<int>> faces_of(m.positions.size());
  for (std::size_t t = 0; t < T; ++t)
    for (int v : m.triangles[t]) faces_of[v].push_back(static_cast<int>(t));
  const double cos_crease = std::cos(crease_angle);
  m.corner_normals.assign(3 * T, Eigen::Vector3d::Zero());
  for (std::size_t t = 0; t < T; ++t) {
    for (int c = 0; c < 3; ++c) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (int f : faces_of[m.triangles[t][c]])
        if (face_normal[f].dot(face_normal[t]) >= cos_crease) sum += weighted[f];
      m.corner_normals[3 * t + c] = sum.norm() > 0 ? sum.normalized() : face_normal[t];
    }
  }
}

double normalise_to_unit_sphere(Mesh& m) {
  Eigen::Vector3d lo = m.positions[0], hi = m.positions[0];
  for (const auto& p : m.positions) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const Eigen::Vector3d centre = 0.5 * (lo + hi);
  double radius = 0.0;
  for (const auto& t : m.triangles)
    for (int v : t) radius = std::max(radius, (m.positions[v] - centre).norm());
  if (!(radius > 0.0)) throw MeshError("the mesh has no extent");
  for (auto& p : m.positions) p = (p - centre) / radius;
  return radius;
}

Mesh make_sphere(int subdivisions) {
  Mesh m;
  const double g = (1.0 + std::sqrt(5.0)) / 2.0;
  m.positions = {{-1, g, 0}, {1, g, 0}, {-1, -g, 0}, {1, -g, 0}, {0, -1, g}, {0, 1, g},
                 {0, -1, -g}, {0, 1, -g}, {g, 0, -1}, {g, 0, 1}, {-g, 0, -1}, {-g, 0, 1}};
  for (auto& p : m.positions) p.normalize();
  m.triangles = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                 {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                 {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                 {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<int, int>, int> midpoint;
    auto mid = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      auto it = midpoint.find(key);
      if (it != midpoint.end()) return it->second;
      m.positions.push_back((m.positions[a] + m.positions[b]).normalized());
      return midpoint[key] = static_cast<int>(m.positions.size() - 1);
    };
    std::vector<std::array<int, 3>> next;
    for (const auto& t : m.triangles) {
      const int ab = mid(t[0], t[1]), bc = mid(t[1], t[2]), ca = mid(t[2], t[0]);
      next.push_back({t[0], ab, ca});
      next.push_back({t[1], bc, ab});
      next.push_back({t[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    m.triangles = std::move(next);
  }
  compute_corner_normals(m, kCreaseAngle);
  return m;
}

Mesh make_torus(double major, double minor, int rings, int sides) {
  Mesh m;
  for (int i = 0; i < rings; ++i) {
    const double u = 2 * std::numbers::pi * i / rings;
    for (int j = 0; j < sides; ++j) {
      const double v = 2 * std::numbers::pi * j / sides;
      const double r = major + minor * std::cos(v);
      m.positions.emplace_back(r * std::cos(u), r * std::sin(u), minor * std::sin(v));
    }
  }
  auto id = [&](int i, int j) { return (i % rings) * sides + (j % sides); };
  for (int i = 0; i < rings; ++i)
    for (int j = 0; j < sides; ++j) {
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  compute_corner_normals(m, kCreaseAngle);
  return m;
}

Mesh load_mesh_or_builtin(std::string_view name) {
  if (name == "sphere") return make_sphere();
  if (name == "torus") return make_torus();
  return load_mesh(std::filesystem::path(name));
}

UpAxis parse_up_axis(std::string_view name) {
  if (name == "z") return UpAxis::z;
  if (name == "y") return UpAxis::y;
  throw std::invalid_argument("must be z or y, not '" + std::string(name) + "'");
}

void orient_mesh(Mesh& mesh, UpAxis up, double turn) {
  // y up to z up is a quarter turn about x: (x, y, z) -> (x, -z, y), which keeps the winding.
  Eigen::Matrix3d R = Eigen::AngleAxisd(turn, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  if (up == UpAxis::y) R = R * Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  for (auto& p : mesh.positions) p = R * p;
  for (auto& n : mesh.corner_normals) n = R * n;
}

}  // namespace gonio::planner
