#include "gonio/geometry/mesh.h"

#include "mesh_reading.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <optional>
#include <sstream>

namespace gonio::geometry {

namespace {

// Corner normals around one vertex: each corner averages the (area-weighted) normals of the
// faces around the vertex within the crease angle of its own face. `corners` are 3t+c.
class VertexSmoother {
 public:
  VertexSmoother(const std::vector<Eigen::Vector3d>& face_normal, const std::vector<Eigen::Vector3d>& weighted,
                 double cos_crease)
      : face_normal_(face_normal), weighted_(weighted), cos_(cos_crease) {}

  void run(const std::uint32_t* corners, std::size_t k, std::vector<Eigen::Vector3d>& out) {
    if (k <= 32) {  // every pair
      for (std::size_t a = 0; a < k; ++a) {
        const std::size_t t = corners[a] / 3;
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        for (std::size_t b = 0; b < k; ++b) {
          const std::size_t f = corners[b] / 3;
          if (face_normal_[f].dot(face_normal_[t]) >= cos_) sum += weighted_[f];
        }
        out[corners[a]] = sum.norm() > 0 ? sum.normalized() : face_normal_[t];
      }
      return;
    }
    // Many faces (a fan's centre, a cone's apex), where every pair would cost k^2: faces with
    // one normal form one group, and the groups go into a k-d tree over normal space whose
    // nodes inside or outside a corner's crease cone are taken or left whole.
    order_.assign(corners, corners + k);
    auto normal_of = [&](std::uint32_t c) -> const Eigen::Vector3d& { return face_normal_[c / 3]; };
    std::sort(order_.begin(), order_.end(), [&](std::uint32_t a, std::uint32_t b) {
      const Eigen::Vector3d &p = normal_of(a), &q = normal_of(b);
      return std::lexicographical_compare(p.data(), p.data() + 3, q.data(), q.data() + 3);
    });
    groups_.clear();
    for (std::uint32_t c : order_) {
      if (groups_.empty() || groups_.back().normal != normal_of(c))
        groups_.push_back({normal_of(c), Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()});
      groups_.back().weight += weighted_[c / 3];
    }
    tree_.assign(groups_.size(), 0);
    std::size_t finite = 0;
    for (std::size_t g = 0; g < groups_.size(); ++g)
      if (groups_[g].normal.allFinite()) tree_[finite++] = static_cast<std::uint32_t>(g);  // others never match
    tree_.resize(finite);
    nodes_.clear();
    if (finite > 0) build(0, static_cast<std::uint32_t>(finite));
    for (auto& g : groups_) g.sum = g.normal.allFinite() ? sum_within_crease(g.normal) : Eigen::Vector3d::Zero();
    std::size_t gi = 0;
    for (std::size_t i = 0; i < order_.size(); ++i) {
      if (i > 0 && normal_of(order_[i]) != normal_of(order_[i - 1])) ++gi;
      const Eigen::Vector3d& sum = groups_[gi].sum;
      out[order_[i]] = sum.norm() > 0 ? sum.normalized() : normal_of(order_[i]);
    }
  }

 private:
  struct Group {
    Eigen::Vector3d normal, weight, sum;
  };
  struct Node {
    Eigen::Vector3d lo, hi, weight;  // bounds of the normals below, their summed weight
    std::uint32_t begin, end;        // in tree_
    std::int32_t left, right;        // children, -1 for a leaf
  };

  std::int32_t build(std::uint32_t begin, std::uint32_t end) {
    const auto id = static_cast<std::int32_t>(nodes_.size());
    Node n{groups_[tree_[begin]].normal, groups_[tree_[begin]].normal, Eigen::Vector3d::Zero(), begin, end, -1, -1};
    for (std::uint32_t i = begin; i < end; ++i) {
      const Group& g = groups_[tree_[i]];
      n.lo = n.lo.cwiseMin(g.normal);
      n.hi = n.hi.cwiseMax(g.normal);
      n.weight += g.weight;
    }
    nodes_.push_back(n);
    if (end - begin > 8) {
      int axis = 0;
      (n.hi - n.lo).maxCoeff(&axis);
      const std::uint32_t mid = begin + (end - begin) / 2;
      std::nth_element(
          tree_.begin() + begin, tree_.begin() + mid, tree_.begin() + end,
          [&](std::uint32_t a, std::uint32_t b) { return groups_[a].normal[axis] < groups_[b].normal[axis]; });
      const std::int32_t left = build(begin, mid);
      const std::int32_t right = build(mid, end);
      nodes_[id].left = left;
      nodes_[id].right = right;
    }
    return id;
  }

  Eigen::Vector3d sum_within_crease(const Eigen::Vector3d& q) {
    constexpr double margin = 1e-12;  // nodes this near the crease are tested group by group
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    stack_.assign(1, 0);
    while (!stack_.empty()) {
      const Node& n = nodes_[stack_.back()];
      stack_.pop_back();
      double lo = 0.0, hi = 0.0;  // of q . x over the node's box
      for (int i = 0; i < 3; ++i) {
        const double a = q[i] * n.lo[i], b = q[i] * n.hi[i];
        lo += std::min(a, b);
        hi += std::max(a, b);
      }
      if (lo >= cos_ + margin) {
        sum += n.weight;
      } else if (!(hi >= cos_ - margin)) {
        continue;
      } else if (n.left < 0) {
        for (std::uint32_t i = n.begin; i < n.end; ++i)
          if (groups_[tree_[i]].normal.dot(q) >= cos_) sum += groups_[tree_[i]].weight;
      } else {
        stack_.push_back(n.left);
        stack_.push_back(n.right);
      }
    }
    return sum;
  }

  const std::vector<Eigen::Vector3d>& face_normal_;
  const std::vector<Eigen::Vector3d>& weighted_;
  double cos_;
  std::vector<std::uint32_t> order_, tree_;
  std::vector<Group> groups_;
  std::vector<Node> nodes_;
  std::vector<std::int32_t> stack_;
};

}  // namespace

double Mesh::area() const {
  double a = 0.0;
  for (const auto& t : triangles)
    a += 0.5 * (positions[t[1]] - positions[t[0]]).cross(positions[t[2]] - positions[t[0]]).norm();
  return a;
}

std::string Mesh::load_note() const {
  std::string note;
  if (degenerate_triangles > 0) note = detail::plural(degenerate_triangles, "zero-area triangle");
  if (duplicate_triangles > 0)
    note += (note.empty() ? "" : " and ") + detail::plural(duplicate_triangles, "duplicate triangle");
  return note.empty() ? note : "dropped " + note;
}

Mesh load_mesh(const std::filesystem::path& path) {
  const detail::Source src(path);
  const std::string ext = detail::lower(path.extension().string());
  if (ext != ".obj" && ext != ".ply" && ext != ".off" && ext != ".stl")
    src.fail("unsupported format '" + ext + "' (use OBJ, PLY, OFF or STL)");
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) src.fail("no such file");
  std::ifstream in(path, std::ios::binary);
  if (!in.good()) src.fail("cannot be opened for reading");
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) src.fail("cannot be opened for reading");
  if (size == 0) src.fail("the file is empty");
  std::string text(size, '\0');
  in.read(text.data(), static_cast<std::streamsize>(size));
  text.resize(static_cast<std::size_t>(in.gcount()));
  if (text.empty()) src.fail("cannot be read");
  if (ext == ".off") return detail::read_off(text, src);
  if (ext == ".ply") return detail::read_ply(text, src);
  if (ext == ".stl") return detail::read_stl(text, src);
  return detail::read_obj(text, src);
}

void compute_corner_normals(Mesh& m, double crease_angle) {
  const std::size_t T = m.triangles.size(), V = m.positions.size();
  std::vector<Eigen::Vector3d> face_normal(T), weighted(T);
  for (std::size_t t = 0; t < T; ++t) {
    const auto& tri = m.triangles[t];
    const Eigen::Vector3d n =
        (m.positions[tri[1]] - m.positions[tri[0]]).cross(m.positions[tri[2]] - m.positions[tri[0]]);
    weighted[t] = n;  // |n| = twice the area: area weighting
    face_normal[t] = n.normalized();
  }
  // The corners (3t + c) around each vertex, vertex by vertex.
  std::vector<std::size_t> start(V + 1, 0);
  for (const auto& tri : m.triangles)
    for (int v : tri) ++start[v + 1];
  for (std::size_t v = 0; v < V; ++v) start[v + 1] += start[v];
  std::vector<std::uint32_t> corners(3 * T);
  {
    std::vector<std::size_t> fill(start.begin(), start.end() - 1);
    for (std::size_t t = 0; t < T; ++t)
      for (int c = 0; c < 3; ++c) corners[fill[m.triangles[t][c]]++] = static_cast<std::uint32_t>(3 * t + c);
  }
  m.corner_normals.assign(3 * T, Eigen::Vector3d::Zero());
  VertexSmoother smoother(face_normal, weighted, std::cos(crease_angle));
  for (std::size_t v = 0; v < V; ++v)
    smoother.run(corners.data() + start[v], start[v + 1] - start[v], m.corner_normals);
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
  m.positions = {{-1, g, 0},  {1, g, 0},  {-1, -g, 0}, {1, -g, 0}, {0, -1, g},  {0, 1, g},
                 {0, -1, -g}, {0, 1, -g}, {g, 0, -1},  {g, 0, 1},  {-g, 0, -1}, {-g, 0, 1}};
  for (auto& p : m.positions) p.normalize();
  m.triangles = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                 {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                 {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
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
  compute_corner_normals(m, detail::kCreaseAngle);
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
  compute_corner_normals(m, detail::kCreaseAngle);
  return m;
}

bool is_builtin_mesh(std::string_view name) {
  return name == "sphere" || name == "torus";
}

Mesh load_mesh_or_builtin(std::string_view name) {
  if (name == "sphere") return make_sphere();
  if (name == "torus") return make_torus();
  return load_mesh(std::filesystem::path(name));
}

void orient_mesh(Mesh& mesh, UpAxis up, double turn) {
  // y up to z up is a quarter turn about x: (x, y, z) -> (x, -z, y), which keeps the winding.
  Eigen::Matrix3d R = Eigen::AngleAxisd(turn, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  if (up == UpAxis::y) R = R * Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  for (auto& p : mesh.positions) p = R * p;
  for (auto& n : mesh.corner_normals) n = R * n;
}

}  // namespace gonio::geometry
