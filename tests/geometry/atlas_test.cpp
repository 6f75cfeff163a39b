#include "gonio/geometry/atlas.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>

#include <gtest/gtest.h>

#include "../test_support.h"

namespace gonio::geometry {
namespace {

using test::Contains;

void expect_consistent(const SurfaceAtlas& a) {
  std::set<std::pair<int, int>> pixels;
  for (std::size_t i = 0; i < a.texels.size(); ++i) {
    const Texel& t = a.texels[i];
    EXPECT_TRUE(pixels.insert({t.x, t.y}).second) << "two points on one texel";
    EXPECT_EQ(a.texel_at[static_cast<std::size_t>(t.y) * a.resolution + t.x], static_cast<int>(i));
    EXPECT_NEAR(t.normal.norm(), 1.0, 1e-12);
    EXPECT_NEAR(t.normal.dot(t.tangent), 0.0, 1e-12);
    EXPECT_NEAR(t.normal.cross(t.tangent).dot(t.bitangent), 1.0, 1e-12);
    EXPECT_GT(t.area, 0.0);
  }
}

TEST(Atlas, GeneratedAtlasCoversTheSphereEvenly) {
  Mesh sphere = make_sphere(4);
  const SurfaceAtlas a = build_atlas(sphere, {.resolution = 256});
  EXPECT_EQ(a.source, "generated; the mesh has no UVs");
  expect_consistent(a);
  EXPECT_GT(a.texels.size(), 256u * 256u / 2);  // at least half the atlas is surface
  EXPECT_NEAR(a.area() / sphere.area(), 1.0, 0.05);
  // Every triangle is sampled, and about in proportion to its area.
  std::vector<int> per_triangle(sphere.triangles.size(), 0);
  for (const auto& t : a.texels) ++per_triangle[t.triangle];
  const auto [lo, hi] = std::minmax_element(per_triangle.begin(), per_triangle.end());
  EXPECT_GE(*lo, 1);
  EXPECT_LE(double(*hi) / double(*lo), 3.0);
  for (const auto& t : a.texels) EXPECT_NEAR(t.position.norm(), 1.0, 2e-3);
}

// A flat grid on [x0, x1] x [0, 1] with its own UVs: u = uv_of_x(x), v = y.
std::string grid_obj(double x0, double x1, int n, double (*uv_of_x)(double)) {
  std::ostringstream o;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      const double x = x0 + (x1 - x0) * i / n, y = double(j) / n;
      o << "v " << x << " " << y << " 0\nvt " << uv_of_x(x) << " " << y << "\n";
    }
  auto id = [&](int i, int j) { return j * (n + 1) + i + 1; };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      // Keep every triangle counter-clockwise in 3D (normal +z).
      const int a = id(i, j), b = id(i + 1, j), c = id(i + 1, j + 1), d = id(i, j + 1);
      o << "f " << a << "/" << a << " " << b << "/" << b << " " << c << "/" << c << "\n";
      o << "f " << a << "/" << a << " " << c << "/" << c << " " << d << "/" << d << "\n";
    }
  return o.str();
}

TEST(Atlas, UsesEvenMeshUvsExactly) {
  Mesh plane = load_mesh(test::write_temp("plane.obj", grid_obj(0, 1, 8, [](double x) { return x; })));
  const SurfaceAtlas a = build_atlas(plane, {.resolution = 64});
  EXPECT_EQ(a.source, "mesh UVs");
  expect_consistent(a);
  EXPECT_EQ(a.texels.size(), 64u * 64u);
  EXPECT_NEAR(a.area(), 1.0, 1e-12);
  for (const auto& t : a.texels) {  // texel centre (x, y) <-> UV (u, 1 - v) <-> position (u, v)
    EXPECT_NEAR(t.position.x(), (t.x + 0.5) / 64, 1e-12);
    EXPECT_NEAR(t.position.y(), 1.0 - (t.y + 0.5) / 64, 1e-12);
    EXPECT_NEAR(t.normal.z(), 1.0, 1e-12);
  }
}

TEST(Atlas, LaysMirroredUvHalvesSideBySide) {
  // u = |x|: the two halves of the plane share one texture, as symmetric models do.
  Mesh plane = load_mesh(test::write_temp("mirror.obj", grid_obj(-1, 1, 8, [](double x) { return std::abs(x); })));
  const SurfaceAtlas a = build_atlas(plane, {.resolution = 64});
  EXPECT_EQ(a.source, "mesh UVs, mirrored halves side by side");
  expect_consistent(a);
  EXPECT_NEAR(a.area(), 2.0, 1e-12);
  for (const auto& t : a.texels) EXPECT_EQ(t.x<32, t.position.x()> 0) << t.x << " " << t.position.x();
}

TEST(Atlas, RejectsTheDucksUnevenUvsUnlessAsked) {
  Mesh duck = load_mesh(test::kDuck);
  normalise_to_unit_sphere(duck);
  // The duck's texture gives most texels to a small part of it: planning on it would leave
  // most of the surface out, so the automatic choice generates an atlas and says why.
  const SurfaceAtlas a = build_atlas(duck, {.resolution = 128});
  EXPECT_TRUE(Contains(a.source, "generated; the mesh's UVs sample it unevenly: "));
  EXPECT_TRUE(Contains(a.source, "of the surface gets no texel"));
  expect_consistent(a);
  EXPECT_NEAR(a.area() / duck.area(), 1.0, 0.05);

  const SurfaceAtlas forced = build_atlas(duck, {.resolution = 1024, .uv = UvSource::mesh});
  EXPECT_TRUE(Contains(forced.source, "mesh UVs, mirrored halves side by side (uneven: "));
  expect_consistent(forced);
  int left = 0;
  for (const auto& t : forced.texels) left += t.x < 512;
  EXPECT_NEAR(double(left) / forced.texels.size(), 0.5, 0.05);
  EXPECT_GT(forced.area() / duck.area(), 0.8);  // 15% of the surface is in texel-less triangles
  // Every texel lies on the triangle it came from.
  for (const auto& t : forced.texels) {
    const auto& tri = duck.triangles[t.triangle];
    const Eigen::Vector3d n = (duck.positions[tri[1]] - duck.positions[tri[0]])
                                  .cross(duck.positions[tri[2]] - duck.positions[tri[0]])
                                  .normalized();
    EXPECT_NEAR(n.dot(t.position - duck.positions[tri[0]]), 0.0, 1e-12);
  }
}

TEST(Atlas, SamplesMeshesWithMoreTrianglesThanCells) {
  const Mesh sphere = make_sphere(5);  // 20480 triangles in 4096 texels
  const SurfaceAtlas a = build_atlas(sphere, {.resolution = 64});
  EXPECT_EQ(a.source, "generated, sampled (more triangles than cells); the mesh has no UVs");
  expect_consistent(a);
  EXPECT_EQ(a.texels.size(), 64u * 64u);
  EXPECT_NEAR(a.area(), sphere.area(), 1e-9);
  // Area-uniform: each octant of the sphere holds an eighth of the points.
  int octant[8] = {};
  for (const auto& t : a.texels) ++octant[(t.position.x() > 0) + 2 * (t.position.y() > 0) + 4 * (t.position.z() > 0)];
  for (int o : octant) EXPECT_NEAR(o / 4096.0, 0.125, 0.01);
}

// A chart atlas, for meshes whose UVs are missing or unusable: texels neighbouring on the atlas
// are neighbours on the surface (no overlap, no fold, gutters between charts), and texels stand
// for about equal areas.
void expect_charts(const Mesh& mesh, int resolution, double max_spread) {
  SCOPED_TRACE(resolution);
  const SurfaceAtlas a = build_atlas(mesh, {.resolution = resolution, .uv = UvSource::generated, .charts = true});
  EXPECT_TRUE(Contains(a.source, "charts (")) << a.source;
  expect_consistent(a);
  // Chart boxes on a skyline: 49, 49 and 42 % of the atlas is surface on the torus, the duck and
  // the bunny.
  EXPECT_GT(a.texels.size(), static_cast<std::size_t>(resolution) * resolution * 40 / 100) << "charts packed loosely";
  for (const auto& uv : a.corner_uv) {
    EXPECT_GE(uv.minCoeff(), 0.0f);
    EXPECT_LE(uv.maxCoeff(), 1.0f);
  }
  // A texel's side on the surface; a neighbour on the atlas lies within a few of them.
  const double side = std::sqrt(mesh.area() / double(a.texels.size()));
  int far = 0, pairs = 0;
  for (const auto& t : a.texels)
    for (const auto& [dx, dy] : {std::pair{1, 0}, std::pair{0, 1}}) {
      if (t.x + dx >= resolution || t.y + dy >= resolution) continue;
      const int n = a.texel_at[static_cast<std::size_t>(t.y + dy) * resolution + t.x + dx];
      if (n < 0) continue;
      ++pairs;
      far += (a.texels[static_cast<std::size_t>(n)].position - t.position).norm() > 4 * side;
    }
  EXPECT_GT(pairs, static_cast<int>(a.texels.size()));
  EXPECT_EQ(far, 0) << "of " << pairs << " neighbouring texels lie apart on the surface";
  // Texels in proportion to area: the surface each stands for, where its triangle got several.
  std::vector<int> per_triangle(mesh.triangles.size(), 0);
  for (const auto& t : a.texels) ++per_triangle[static_cast<std::size_t>(t.triangle)];
  std::vector<double> density;
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t)
    if (per_triangle[t] >= 8) {
      const auto& tri = mesh.triangles[t];
      const double area = 0.5 * (mesh.positions[tri[1]] - mesh.positions[tri[0]])
                                    .cross(mesh.positions[tri[2]] - mesh.positions[tri[0]])
                                    .norm();
      density.push_back(area / per_triangle[t]);
    }
  ASSERT_GT(density.size(), 50u);
  std::sort(density.begin(), density.end());
  EXPECT_LT(density[density.size() * 9 / 10] / density[density.size() / 10], max_spread);
}

TEST(Atlas, ChartsForMeshesWithoutUsableUvs) {
  expect_charts(make_torus(), 256, 2.0);
  Mesh duck = load_mesh(test::kDuck);  // its own UVs set aside
  normalise_to_unit_sphere(duck);
  expect_charts(duck, 512, 2.5);
}

TEST(Atlas, ChartsForAScannedMesh) {
  const char* bunny = "/usr/share/doc/opencv-doc/examples/viz/data/bunny.ply";  // Debian's opencv-doc
  if (!std::filesystem::exists(bunny)) GTEST_SKIP() << bunny << " is missing: run .ci/install-deps";
  Mesh mesh = load_mesh(bunny);
  normalise_to_unit_sphere(mesh);
  expect_charts(mesh, 1024, 3.0);
}

// Separate triangles on a sphere, each a chart of its own.
Mesh triangle_soup(int count) {
  Mesh soup;
  for (int k = 0; k < count; ++k) {
    const double z = 2.0 * (k + 0.5) / count - 1.0, r = std::sqrt(1 - z * z), phi = 2.399963 * k;  // a Fibonacci sphere
    const Eigen::Vector3d p(0.5 * r * std::cos(phi), 0.5 * r * std::sin(phi), 0.5 * z);
    const Eigen::Vector3d n = p.normalized(), t = n.unitOrthogonal() * 0.01, b = n.cross(t);
    const int first = static_cast<int>(soup.positions.size());
    soup.positions.insert(soup.positions.end(), {p, p + t, p + b});
    soup.triangles.push_back({first, first + 1, first + 2});
  }
  compute_corner_normals(soup, 1.0);
  return soup;
}

TEST(Atlas, ChartsThatCannotFitFallBackToCells) {
  // 3,000 charts needing a cell of 3 x 3 texels or more: far too many for 64^2 texels, where one
  // cell per pair of triangles still fits. And 300: cells of 3 x 3 at no size would fit (441),
  // but any chart of some size takes 4 x 4 (256 fit), so they do not either.
  for (int count : {3000, 300}) {
    SCOPED_TRACE(count);
    const SurfaceAtlas a =
        build_atlas(triangle_soup(count), {.resolution = 64, .uv = UvSource::generated, .charts = true});
    EXPECT_TRUE(Contains(a.source, "charts does not fit 64^2 texels")) << a.source;
    EXPECT_FALSE(Contains(a.source, "CGAL's LSCM)")) << a.source;
    expect_consistent(a);
    EXPECT_GT(a.texels.size(), count == 3000 ? 1000u : 250u);
  }
}

TEST(Atlas, ClearErrors) {
  const Mesh sphere = make_sphere(2);
  try {
    build_atlas(sphere, {.resolution = 64, .uv = UvSource::mesh});
    FAIL() << "no error";
  } catch (const MeshError& e) {
    EXPECT_TRUE(Contains(e.what(), "cannot use the mesh's UVs: the mesh has no UVs"));
  }
  try {
    build_atlas(sphere, {.resolution = 4});
    FAIL() << "no error";
  } catch (const MeshError& e) {
    EXPECT_TRUE(Contains(e.what(), "resolution"));
  }
  try {
    build_atlas(load_mesh(test::write_temp("tiled.obj", grid_obj(0, 1, 2, [](double x) { return 3 * x; }))),
                {.resolution = 64, .uv = UvSource::mesh});
    FAIL() << "no error";
  } catch (const MeshError& e) {
    EXPECT_TRUE(Contains(e.what(), "cannot use the mesh's UVs: the mesh's UVs leave [0,1]"));
  }
}

}  // namespace
}  // namespace gonio::geometry
