// The renderer against closed forms: a flat patch's pixels give back the BRDF, a floating
// square casts the shadow that ray geometry predicts.

#include "gonio/gpu/renderer.h"

#include <cmath>

#include <gtest/gtest.h>

#include "gonio/gpu/context.h"
#include "gonio/planner/brdf.h"
#include "gpu_test_support.h"

namespace gonio::gpu {
namespace {

namespace gp = gonio::planner;
constexpr double kDeg = std::numbers::pi / 180.0;

// A square of half-size h at height z, facing +z, as n x n quads.
void add_square(geometry::Mesh& m, double h, double z, int n) {
  const int first = static_cast<int>(m.positions.size());
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) m.positions.emplace_back(-h + 2 * h * i / n, -h + 2 * h * j / n, z);
  auto id = [&](int i, int j) { return first + j * (n + 1) + i; };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
}

// Where the ray through pixel (u, v) meets the plane z = 0.
Eigen::Vector3d on_ground(const PinholeCamera& camera, int u, int v) {
  const Eigen::Vector3d c = camera.centre(), ray = camera.ray(u + 0.5, v + 0.5);
  return c + (-c.z() / ray.z()) * ray;
}

// The BRDF value a pixel shows: its radiance divided by the irradiance at p.
double recovered_brdf(const RenderedImage& img, std::size_t k, const Eigen::Vector3d& p, const PointLight& light) {
  const Eigen::Vector3d to_light = light.position - p;
  return img.radiance[k] * to_light.squaredNorm() / (light.intensity * to_light.normalized().z());
}

TEST(Renderer, FlatPatchGivesBackItsBrdf) {
  SKIP_WITHOUT_GPU();
  geometry::Mesh plane;
  add_square(plane, 0.7, 0.0, 4);
  geometry::compute_corner_normals(plane, 60 * kDeg);
  const auto atlas = geometry::build_atlas(plane, {.resolution = 64});
  Renderer renderer(plane, atlas);
  const double beta[4] = {0.3, -0.8, 0.8, 10.0};
  renderer.set_uniform_parameters(beta);
  const auto camera = PinholeCamera::looking_at({0.4, -0.3, 3.0}, 30 * kDeg, 160, 120);
  const PointLight light{{-0.6, 0.5, 2.2}, 5.0};
  const RenderedImage img = renderer.render(camera, light);
  ASSERT_EQ(img.radiance.size(), 160u * 120u);

  gp::LafortuneModel model;
  int checked = 0, within = 0, highlight = 0;
  for (int v = 0; v < img.height; ++v)
    for (int u = 0; u < img.width; ++u) {
      const std::size_t k = static_cast<std::size_t>(v) * img.width + u;
      const Eigen::Vector3d c = camera.centre(), p = on_ground(camera, u, v);
      const bool inside = std::abs(p.x()) < 0.69 && std::abs(p.y()) < 0.69;
      const bool outside = std::abs(p.x()) > 0.71 || std::abs(p.y()) > 0.71;
      if (outside) {
        EXPECT_EQ(img.object[k], 0) << u << "," << v;
        continue;
      }
      if (!inside) continue;  // the patch's edge
      ASSERT_EQ(img.object[k], 1) << u << "," << v;
      EXPECT_EQ(img.shadow[k], 0);
      const Eigen::Vector3d wi = (light.position - p).normalized(), wo = (c - p).normalized();
      const double f = model.value(beta, wi, wo);
      const double recovered = recovered_brdf(img, k, p, light);
      ++checked;
      within += std::abs(recovered - f) <= 0.01 * f;
      highlight += f > 0.35;  // the lobe contributes, not only rho_d
    }
  EXPECT_GT(checked, 5000);
  EXPECT_GT(highlight, 200);
  EXPECT_GE(within, checked * 99 / 100) << within << " of " << checked;
}

TEST(Renderer, ReadsSpatiallyVaryingParametersThroughTheAtlas) {
  SKIP_WITHOUT_GPU();
  geometry::Mesh plane;
  add_square(plane, 0.7, 0.0, 6);
  geometry::compute_corner_normals(plane, 60 * kDeg);
  const auto atlas = geometry::build_atlas(plane, {.resolution = 128});
  Renderer renderer(plane, atlas);
  // Matte on the left (x < 0), glossy and brighter on the right.
  const double left[4] = {0.2, -0.8, 0.8, 10.0}, right[4] = {0.6, -1.0, 1.0, 30.0};
  std::vector<float> map(static_cast<std::size_t>(128) * 128 * 4, 0.0f);
  for (const auto& t : atlas.texels) {
    const double* b = t.position.x() < 0 ? left : right;
    for (int c = 0; c < 4; ++c) map[(static_cast<std::size_t>(t.y) * 128 + t.x) * 4 + c] = static_cast<float>(b[c]);
  }
  renderer.set_parameters(map);
  const auto camera = PinholeCamera::looking_at({0.3, -0.5, 3.0}, 30 * kDeg, 160, 160);
  const PointLight light{{0.2, 0.6, 2.5}, 4.0};
  const RenderedImage img = renderer.render(camera, light);
  gp::LafortuneModel model;
  int checked[2] = {}, within[2] = {};
  for (int v = 0; v < img.height; ++v)
    for (int u = 0; u < img.width; ++u) {
      const std::size_t k = static_cast<std::size_t>(v) * img.width + u;
      const Eigen::Vector3d c = camera.centre(), p = on_ground(camera, u, v);
      // Away from the patch's rim and from the seam at x = 0 (one atlas texel is ~0.03 wide).
      if (std::abs(p.x()) > 0.66 || std::abs(p.y()) > 0.66 || std::abs(p.x()) < 0.05) continue;
      const int side = p.x() > 0;
      const Eigen::Vector3d wi = (light.position - p).normalized(), wo = (c - p).normalized();
      const double f = model.value(side ? right : left, wi, wo);
      const double recovered = recovered_brdf(img, k, p, light);
      ++checked[side];
      within[side] += std::abs(recovered - f) <= 0.01 * f;
    }
  for (int side : {0, 1}) {
    EXPECT_GT(checked[side], 3000) << side;
    EXPECT_GE(within[side], checked[side] * 99 / 100)
        << "side " << side << ": " << within[side] << " of " << checked[side];
  }
}

// Two materials on one object: every pixel is what a render of the whole object in one of the
// two would show there. A lookup that strays across a chart's border into the other material
// (or onto a pixel no texel fills) makes pixels that neither render has.
TEST(Renderer, TwoMaterialsMakeNoPixelThatNeitherMaterialMakes) {
  SKIP_WITHOUT_GPU();
  geometry::Mesh torus = geometry::make_torus();
  geometry::normalise_to_unit_sphere(torus);
  const auto atlas = geometry::build_atlas(torus, {.resolution = 256});
  const double paint[4] = {0.20, -1.0, 1.0, 60.0}, clay[4] = {0.55, -0.25, 0.25, 2.0};
  const int R = atlas.resolution;
  std::vector<float> mixed(static_cast<std::size_t>(R) * R * 4, 0.0f);
  for (const auto& t : atlas.texels)
    for (int c = 0; c < 4; ++c)
      mixed[(static_cast<std::size_t>(t.y) * R + t.x) * 4 + c] =
          static_cast<float>(t.position.z() >= 0 ? paint[c] : clay[c]);
  Renderer renderer(torus, atlas);
  const std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> views = {
      {{0.4, -3.0, 1.2}, {-1.0, -2.5, 1.5}}, {{2.0, 2.0, 1.0}, {2.5, 0.5, -1.5}}, {{0.1, 0.2, 3.0}, {1.5, -1.0, 2.5}}};
  int object = 0, stray = 0;
  for (const auto& [eye, lamp] : views) {
    const auto camera = PinholeCamera::looking_at(eye, 40 * kDeg, 200, 200);
    const PointLight light{lamp, 5.0};
    renderer.set_parameters(mixed);
    const RenderedImage both = renderer.render(camera, light);
    renderer.set_uniform_parameters(paint);
    const RenderedImage p = renderer.render(camera, light);
    renderer.set_uniform_parameters(clay);
    const RenderedImage c = renderer.render(camera, light);
    for (std::size_t k = 0; k < both.radiance.size(); ++k) {
      if (!both.object[k]) continue;
      ++object;
      const double v = both.radiance[k], tol = 1e-5 + 1e-4 * v;
      stray += std::abs(v - p.radiance[k]) > tol && std::abs(v - c.radiance[k]) > tol;
    }
  }
  EXPECT_GT(object, 20000);
  EXPECT_EQ(stray, 0) << stray << " of " << object << " object pixels";
}

bool segment_hits_square(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double h, double z) {
  if ((a.z() - z) * (b.z() - z) >= 0) return false;
  const double t = (z - a.z()) / (b.z() - a.z());
  const Eigen::Vector3d q = a + t * (b - a);
  return std::abs(q.x()) <= h && std::abs(q.y()) <= h;
}

TEST(Renderer, CastsTheShadowRaysPredict) {
  SKIP_WITHOUT_GPU();
  geometry::Mesh scene;
  add_square(scene, 0.7, 0.0, 4);
  add_square(scene, 0.15, 0.3, 1);  // floating above the patch
  geometry::compute_corner_normals(scene, 60 * kDeg);
  const auto atlas = geometry::build_atlas(scene, {.resolution = 64});
  Renderer renderer(scene, atlas);
  const double beta[4] = {0.5, -0.8, 0.8, 10.0};
  renderer.set_uniform_parameters(beta);
  const auto camera = PinholeCamera::looking_at({0.2, -0.4, 3.0}, 30 * kDeg, 200, 200);
  const PointLight light{{0.9, 0.6, 2.0}, 3.0};
  const RenderedImage img = renderer.render(camera, light);

  int plane = 0, agree = 0, shadowed = 0;
  for (int v = 0; v < img.height; ++v)
    for (int u = 0; u < img.width; ++u) {
      const std::size_t k = static_cast<std::size_t>(v) * img.width + u;
      const Eigen::Vector3d c = camera.centre(), p = on_ground(camera, u, v);
      if (std::abs(p.x()) > 0.69 || std::abs(p.y()) > 0.69) continue;
      if (segment_hits_square(c, p, 0.16, 0.3)) continue;  // the floating square (and its rim) in front
      ++plane;
      const bool expected = segment_hits_square(p, light.position, 0.15, 0.3);
      shadowed += expected;
      agree += expected == (img.shadow[k] != 0);
      if (img.shadow[k]) {
        EXPECT_EQ(img.radiance[k], 0.0f);
      }
    }
  EXPECT_GT(shadowed, 300);
  EXPECT_GE(agree, plane * 99 / 100) << agree << " of " << plane;
}

TEST(Renderer, RefusesImpossibleSetUps) {
  SKIP_WITHOUT_GPU();
  geometry::Mesh plane;
  add_square(plane, 0.7, 0.0, 1);
  geometry::compute_corner_normals(plane, 60 * kDeg);
  const auto atlas = geometry::build_atlas(plane, {.resolution = 16});
  Renderer renderer(plane, atlas);
  EXPECT_THROW(renderer.render(PinholeCamera::looking_at({0, 0, 3}, 0.5, 0, 10), {{0, 1, 2}, 1}),
               std::invalid_argument);
  EXPECT_THROW(renderer.render(PinholeCamera::looking_at({0, 0, 0.5}, 0.5, 10, 10), {{0, 1, 2}, 1}),
               std::invalid_argument);
  EXPECT_THROW(renderer.render(PinholeCamera::looking_at({0, 0, 3}, 0.5, 10, 10), {{0, 0.2, 0.2}, 1}),
               std::invalid_argument);
  EXPECT_THROW(renderer.set_parameters(std::vector<float>(7)), std::invalid_argument);
}

}  // namespace
}  // namespace gonio::gpu
