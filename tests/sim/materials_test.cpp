#include "gonio/sim/materials.h"

#include <cmath>
#include <memory>
#include <numbers>

#include <algorithm>

#include <gtest/gtest.h>

#include "gonio/gpu/context.h"
#include "gonio/motion/kinematics.h"
#include "gonio/sim/scene.h"

namespace gonio::sim {
namespace {

float at(const std::vector<float>& map, const geometry::SurfaceAtlas& a, const geometry::Texel& t, int c) {
  return map[(static_cast<std::size_t>(t.y) * a.resolution + t.x) * 4 + c];
}

TEST(Materials, MixedPutsPaintAboveTheEquatorAndClayBelow) {
  const geometry::Mesh sphere = geometry::make_sphere(3);
  const auto atlas = geometry::build_atlas(sphere, {.resolution = 64});
  const auto map = parameter_map(atlas, SceneMaterial::named("mixed"));
  const auto& clay = bundled_materials()[0];
  const auto& paint = bundled_materials()[1];
  ASSERT_EQ(clay.name, "clay");
  ASSERT_EQ(paint.name, "paint");
  int painted = 0;
  for (const auto& t : atlas.texels) {
    const auto& want = t.position.z() >= 0 ? paint : clay;
    for (int c = 0; c < 4; ++c) EXPECT_FLOAT_EQ(at(map, atlas, t, c), static_cast<float>(want.beta[c]));
    painted += t.position.z() >= 0;
  }
  EXPECT_NEAR(double(painted) / atlas.texels.size(), 0.5, 0.05);
}

TEST(Materials, PatchesAreDistinctSeededAndCoverTheSurface) {
  const geometry::Mesh sphere = geometry::make_sphere(3);
  const auto atlas = geometry::build_atlas(sphere, {.resolution = 64});
  const SceneMaterial a = SceneMaterial::named("patches", 7), b = SceneMaterial::named("patches", 7),
                      c = SceneMaterial::named("patches", 8);
  auto beta = [](const SceneMaterial& m, const Eigen::Vector3d& p) { return *m.at(p).one_lobe(); };
  std::vector<std::array<double, 4>> seen;
  std::vector<int> count;
  for (const auto& t : atlas.texels) {
    const auto p = beta(a, t.position);
    EXPECT_EQ(p, beta(b, t.position));  // the same seed, the same material
    auto it = std::find(seen.begin(), seen.end(), p);
    if (it == seen.end()) {
      seen.push_back(p);
      count.push_back(0);
      it = seen.end() - 1;
    }
    ++count[it - seen.begin()];
  }
  ASSERT_GE(seen.size(), 2u);
  ASSERT_LE(seen.size(), static_cast<std::size_t>(SceneMaterial::kPatches));
  for (const auto& p : seen) {
    EXPECT_GE(p[0], 0.05);
    EXPECT_LT(p[0], 0.6);
    EXPECT_GE(p[3], 3.0);
    EXPECT_LT(p[3], 80.0);
    EXPECT_DOUBLE_EQ(p[1], -p[2]);
    EXPECT_GE(std::pow(p[2], p[3]), 0.1 - 1e-9);  // the highlight's peak shows
    EXPECT_LE(std::pow(p[2], p[3]), 2.0 + 1e-9);
  }
  int differ = 0;
  for (const auto& t : atlas.texels) differ += beta(a, t.position) != beta(c, t.position);
  EXPECT_GT(differ, static_cast<int>(atlas.texels.size() / 2));  // another seed, other patches
}

TEST(Materials, NamesNumbersAndErrors) {
  const geometry::Mesh sphere = geometry::make_sphere(2);
  const auto atlas = geometry::build_atlas(sphere, {.resolution = 32});
  const auto metal = parameter_map(atlas, SceneMaterial::named("metal"));
  EXPECT_FLOAT_EQ(at(metal, atlas, atlas.texels[0], 3), 120.0f);
  const auto numbers = parameter_map(atlas, SceneMaterial::numbers({0.1, -0.5, 0.5, 7}));
  EXPECT_FLOAT_EQ(at(numbers, atlas, atlas.texels[5], 0), 0.1f);
  EXPECT_FLOAT_EQ(at(numbers, atlas, atlas.texels[5], 3), 7.0f);
  try {
    SceneMaterial::named("velvet");
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("no material 'velvet'"), std::string::npos);
  }
  EXPECT_THROW(SceneMaterial::numbers({1, 2}), std::invalid_argument);
}

// The simulated scene in a mixed material: every object pixel is one that the scene in paint or
// in clay alone shows there (a lookup across a chart border would make pixels neither has).
TEST(Scene, MixedMaterialMakesNoPixelThatNeitherMaterialMakes) {
  try {
    gpu::GlContext::create();
  } catch (const gpu::GpuError& e) {
    GTEST_SKIP() << "no GL context: " << e.what();
  }
  SimConfig sim;
  sim.camera_fov = 20 * std::numbers::pi / 180;
  sim.lamp_intensity = 5;
  sim.scene.mesh = "torus";
  sim.scene.radius = 0.12;
  auto scene_in = [&](const std::string& material) {
    SimConfig s = sim;
    s.scene.material = std::make_shared<const SceneMaterial>(SceneMaterial::named(material));
    return std::make_unique<Scene>(s);
  };
  auto mixed = scene_in("mixed"), paint = scene_in("paint"), clay = scene_in("clay");
  const std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> poses = {{{0.6, 0.0, 0.0}, {0.0, 0.4596, 0.4596}},
                                                                          {{0.0, -0.6, 0.0}, {0.3, -0.5, 0.3}},
                                                                          {{0.3, -0.4, 0.3}, {-0.4, -0.3, 0.35}},
                                                                          {{0.1, 0.1, 0.59}, {0.5, 0.0, 0.3}}};
  std::size_t lit = 0, stray = 0;
  for (const auto& [camera, light] : poses) {
    drivers::RigPose pose;
    pose.camera_in_object = camera;
    pose.light_in_object = light;
    const auto m = mixed->radiance(pose, 1.0, 320, 240), p = paint->radiance(pose, 1.0, 320, 240),
               c = clay->radiance(pose, 1.0, 320, 240);
    for (std::size_t k = 0; k < m.size(); ++k) {
      if (m[k] <= 0 && p[k] <= 0 && c[k] <= 0) continue;
      ++lit;
      const double tol = 1e-6 + 1e-4 * m[k];
      stray += std::abs(m[k] - p[k]) > tol && std::abs(m[k] - c[k]) > tol;
    }
  }
  EXPECT_GT(lit, 10000u);
  EXPECT_EQ(stray, 0u) << stray << " of " << lit << " lit pixels";
}

}  // namespace
}  // namespace gonio::sim
