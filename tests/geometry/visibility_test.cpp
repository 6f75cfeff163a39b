#include "gonio/geometry/visibility.h"

#include <cmath>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "gonio/planner/search.h"

namespace gonio::geometry {
namespace {

bool bit(const TexelBits& b, std::size_t i) {
  return (b[i >> 6] >> (i & 63)) & 1;
}

// Reference: is the segment from p (nudged along n) to eye free of every triangle?
bool ray_clear(const Mesh& m, const Eigen::Vector3d& p, const Eigen::Vector3d& n, const Eigen::Vector3d& eye) {
  const Eigen::Vector3d o = p + 1e-6 * n;
  const Eigen::Vector3d d = eye - o;
  for (const auto& t : m.triangles) {
    const Eigen::Vector3d& a = m.positions[t[0]];
    const Eigen::Vector3d e1 = m.positions[t[1]] - a, e2 = m.positions[t[2]] - a;
    const Eigen::Vector3d pv = d.cross(e2);
    const double det = e1.dot(pv);
    if (std::abs(det) < 1e-14) continue;
    const Eigen::Vector3d tv = o - a;
    const double u = tv.dot(pv) / det;
    if (u < 0 || u > 1) continue;
    const Eigen::Vector3d qv = tv.cross(e1);
    const double v = d.dot(qv) / det;
    if (v < 0 || u + v > 1) continue;
    const double s = e2.dot(qv) / det;
    if (s > 1e-9 && s < 1.0) return false;
  }
  return true;
}

struct Agreement {
  int facing = 0, occluded = 0, disagree = 0;
};

Agreement compare_with_rays(const Visibility& vis, const Mesh& mesh, const SurfaceAtlas& atlas,
                            const Eigen::Vector3d& eye, double cos_max, int stride) {
  TexelBits bits;
  vis.reachable_from(eye, cos_max, bits);
  Agreement a;
  for (std::size_t i = 0; i < atlas.texels.size(); i += stride) {
    const Texel& t = atlas.texels[i];
    const Eigen::Vector3d to_eye = (eye - t.position).normalized();
    if (!(to_eye.dot(t.normal) > cos_max)) {
      EXPECT_FALSE(bit(bits, i)) << "a texel beyond the angle limit counted as reachable";
      continue;
    }
    ++a.facing;
    const bool clear = ray_clear(mesh, t.position, t.normal, eye);
    a.occluded += !clear;
    a.disagree += clear != bit(bits, i);
  }
  return a;
}

TEST(Visibility, ConvexSphereIsReachableWhereverItFaces) {
  Mesh sphere = make_sphere(4);
  const SurfaceAtlas atlas = build_atlas(sphere, {.resolution = 128});
  const double cos_max = std::cos(80.0 * std::numbers::pi / 180);
  DepthMapVisibility shadow(sphere, atlas.texels, {});
  UnoccludedVisibility exact(atlas.texels);
  const RayVisibility rays(sphere, atlas.texels);
  for (const auto& d : planner::fibonacci_sphere(12)) {
    TexelBits a, b;
    rays.reachable_from(3.0 * d, cos_max, a);
    exact.reachable_from(3.0 * d, cos_max, b);
    EXPECT_EQ(a, b) << "a ray from a convex surface towards where it faces hit it";
  }
  for (const auto& d : planner::fibonacci_sphere(12)) {
    TexelBits a, b;
    shadow.reachable_from(3.0 * d, cos_max, a);
    exact.reachable_from(3.0 * d, cos_max, b);
    int facing = 0, missed = 0, extra = 0;
    for (std::size_t i = 0; i < atlas.texels.size(); ++i) {
      facing += bit(b, i);
      missed += bit(b, i) && !bit(a, i);
      extra += bit(a, i) && !bit(b, i);
    }
    EXPECT_GT(facing, 1000);
    EXPECT_EQ(extra, 0);
    EXPECT_LE(missed, facing / 200) << "more than 0.5% of the facing texels wrongly shadowed";
  }
}

Agreement torus_against_rays(const Visibility& vis, const Mesh& torus, const SurfaceAtlas& atlas) {
  const double cos_max = std::cos(80.0 * std::numbers::pi / 180);
  Agreement total;
  for (const Eigen::Vector3d& eye : {Eigen::Vector3d(3, 0, 0.4), Eigen::Vector3d(0.5, 2.5, 1.2),
                                     Eigen::Vector3d(-2.2, -1.5, 0.2), Eigen::Vector3d(0.3, 0.2, 3)}) {
    const Agreement a = compare_with_rays(vis, torus, atlas, eye, cos_max, 5);
    total.facing += a.facing;
    total.occluded += a.occluded;
    total.disagree += a.disagree;
  }
  return total;
}

Mesh unit_torus() {
  Mesh torus = make_torus(1.0, 0.4, 48, 24);
  normalise_to_unit_sphere(torus);
  return torus;
}

TEST(Visibility, TorusShadowsItselfAsRayCastingSays) {
  const Mesh torus = unit_torus();
  const SurfaceAtlas atlas = build_atlas(torus, {.resolution = 128});
  const Agreement total = torus_against_rays(DepthMapVisibility(torus, atlas.texels, {}), torus, atlas);
  EXPECT_GT(total.occluded, total.facing / 20) << "the views should show real self-shadowing";
  EXPECT_LE(total.disagree, total.facing / 50) << total.disagree << " of " << total.facing;
}

// Embree's rays against the reference's: they differ only where a ray grazes an edge (float
// against double, and the nudge off the triangle's plane rather than along the shading normal).
TEST(Visibility, RaysShadowTheTorusAsTheReferenceDoes) {
  const Mesh torus = unit_torus();
  const SurfaceAtlas atlas = build_atlas(torus, {.resolution = 128});
  const Agreement total = torus_against_rays(RayVisibility(torus, atlas.texels), torus, atlas);
  EXPECT_GT(total.occluded, total.facing / 20) << "the views should show real self-shadowing";
  EXPECT_LE(total.disagree, total.facing / 1000) << total.disagree << " of " << total.facing;
  RecordProperty("disagree", total.disagree);
  RecordProperty("facing", total.facing);
}

// Past the 250k triangles where the BVH is built at high quality: the subdivided torus has
// the same surface, so the same texels shadowed.
TEST(Visibility, RaysAgreeOnAFinelySubdividedTorus) {
  const Mesh coarse = unit_torus();
  const Mesh fine = [] {
    Mesh t = make_torus(1.0, 0.4, 48 * 24, 24 * 12);  // 663,552 triangles
    normalise_to_unit_sphere(t);
    return t;
  }();
  ASSERT_GT(fine.triangles.size(), 250'000u);
  const SurfaceAtlas atlas = build_atlas(fine, {.resolution = 64});
  const RayVisibility vis(fine, atlas.texels);
  const double cos_max = std::cos(80.0 * std::numbers::pi / 180);
  int facing = 0, disagree = 0, occluded = 0;
  for (const Eigen::Vector3d& eye : {Eigen::Vector3d(3, 0, 0.4), Eigen::Vector3d(-2.2, -1.5, 0.2)}) {
    TexelBits bits;
    vis.reachable_from(eye, cos_max, bits);
    for (std::size_t i = 0; i < atlas.texels.size(); i += 3) {
      const Texel& t = atlas.texels[i];
      if (!((eye - t.position).normalized().dot(t.normal) > cos_max)) continue;
      ++facing;
      // Against the coarse torus: the fine one's texels lie within its chords' sagitta (1e-3).
      const bool clear = ray_clear(coarse, t.position + 2e-3 * t.normal, t.normal, eye);
      occluded += !clear;
      disagree += clear != bit(bits, i);
    }
  }
  EXPECT_GT(occluded, facing / 20);
  EXPECT_LE(disagree, facing / 500) << disagree << " of " << facing;
  RecordProperty("disagree", disagree);
  RecordProperty("facing", facing);
}

TEST(Visibility, FieldOfViewCutsTheImage) {
  Mesh sphere = make_sphere(3);
  const SurfaceAtlas atlas = build_atlas(sphere, {.resolution = 128});
  const Eigen::Vector3d eye(0, 0, 3);
  TexelBits wide, narrow;
  inside_field_of_view(atlas.texels, eye, 2 * std::asin(1.0 / 3.0) + 1e-3, wide);
  inside_field_of_view(atlas.texels, eye, 10.0 * std::numbers::pi / 180, narrow);
  int in_wide = 0, in_narrow = 0;
  for (std::size_t i = 0; i < atlas.texels.size(); ++i) {
    in_wide += bit(wide, i);
    in_narrow += bit(narrow, i);
    if (bit(narrow, i)) {
      const Eigen::Vector3d q = atlas.texels[i].position - eye;
      EXPECT_LE(std::abs(q.x()), std::tan(5.0 * std::numbers::pi / 180) * -q.z() + 1e-12);
    }
  }
  EXPECT_EQ(in_wide, static_cast<int>(atlas.texels.size()));
  EXPECT_GT(in_narrow, 0);
  EXPECT_LT(in_narrow, in_wide / 10);
}

}  // namespace
}  // namespace gonio::geometry
