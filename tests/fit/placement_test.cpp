// The placement estimator on silhouettes it made itself: what it finds is what it was shown.
#include "gonio/fit/placement.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <gtest/gtest.h>

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// A box 0.1 x 0.06 x 0.04 m, centred: no symmetry about z but a half turn's.
gonio::geometry::Mesh box_at(double turn) {
  gonio::geometry::Mesh m;
  for (int i = 0; i < 8; ++i)
    m.positions.emplace_back(i & 1 ? 0.05 : -0.05, i & 2 ? 0.03 : -0.03, i & 4 ? 0.02 : -0.02);
  m.triangles = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                 {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  gonio::geometry::orient_mesh(m, gonio::geometry::UpAxis::z, turn);
  return m;
}

std::vector<gonio::fit::SilhouetteView> views_of(const gonio::fit::MeshAtTurn& mesh, const Eigen::Vector3d& offset,
                                                 double turn) {
  std::vector<gonio::fit::SilhouetteView> out;
  const gonio::geometry::Mesh placed = mesh(turn);
  for (int k = 0; k < 6; ++k) {
    const double a = 2.0 * std::numbers::pi * k / 6, e = (k % 2 ? 40 : 15) * kDeg;
    const Eigen::Vector3d eye =
        0.5 * Eigen::Vector3d(std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e));
    gonio::fit::SilhouetteView v{gonio::geometry::PinholeCamera::looking_at(eye, 30 * kDeg, 320, 240), {}};
    v.mask = gonio::fit::silhouette_of(placed, offset, v.camera);
    out.push_back(std::move(v));
  }
  return out;
}

}  // namespace

TEST(Placement, FindsTheOffsetAndTurnItWasShown) {
  const Eigen::Vector3d offset(0.012, -0.008, 0.005);
  const double turn = 25 * kDeg;
  const auto views = views_of(box_at, offset, turn);
  const gonio::fit::Placement p = gonio::fit::estimate_placement(box_at, views);
  EXPECT_TRUE(p.turn_determined);
  EXPECT_LT((p.offset - offset).norm(), 0.5e-3) << p.offset.transpose();
  // A box is the same after half a turn: either is right.
  const double err = std::abs(std::remainder(p.turn - turn, std::numbers::pi));
  EXPECT_LT(err, 0.5 * kDeg) << p.turn / kDeg;
  EXPECT_LT(p.disagreement, 0.01);
  ASSERT_EQ(p.per_view.size(), views.size());
}

TEST(Placement, KeepsTheGuessedTurnOfAShapeSymmetricAboutTheAxis) {
  // A cylinder of 64 sides turned by a whole side looks the same from every view.
  auto cylinder = [](double turn) {
    gonio::geometry::Mesh m;
    constexpr int kSides = 64;
    for (int i = 0; i < kSides; ++i)
      for (double z : {-0.03, 0.03}) {
        const double a = turn + 2.0 * std::numbers::pi * i / kSides;
        m.positions.emplace_back(0.05 * std::cos(a), 0.05 * std::sin(a), z);
      }
    for (int i = 0; i < kSides; ++i) {
      const int j = (i + 1) % kSides;
      m.triangles.push_back({2 * i, 2 * j, 2 * i + 1});
      m.triangles.push_back({2 * j, 2 * j + 1, 2 * i + 1});
    }
    return m;
  };
  gonio::fit::PlacementOptions o;
  o.turn = 10 * kDeg;
  o.turn_steps = 64;  // each step a whole side: the silhouettes do not change
  const Eigen::Vector3d offset(-0.006, 0.01, 0.0);
  const gonio::fit::Placement p = gonio::fit::estimate_placement(cylinder, views_of(cylinder, offset, 0.0), o);
  EXPECT_FALSE(p.turn_determined);
  EXPECT_DOUBLE_EQ(p.turn, 10 * kDeg);
  EXPECT_LT((p.offset - offset).norm(), 0.5e-3) << p.offset.transpose();
}

TEST(Placement, RefusesSilhouettesItCannotUse) {
  auto views = views_of(box_at, Eigen::Vector3d::Zero(), 0.0);
  EXPECT_THROW(gonio::fit::estimate_placement(box_at, {}), std::invalid_argument);
  auto wrong_size = views;
  wrong_size[1].mask.resize(10);
  try {
    gonio::fit::estimate_placement(box_at, wrong_size);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "view 1: its mask has 10 pixels, its camera 320 x 240");
  }
  auto scaled = views;
  for (auto& m : scaled[0].mask) m *= 255;
  try {
    gonio::fit::estimate_placement(box_at, scaled);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "view 0: a mask holds 0 (background) and 1 (object) only");
  }
  auto empty = views;
  std::fill(empty[2].mask.begin(), empty[2].mask.end(), 0);
  try {
    gonio::fit::estimate_placement(box_at, empty);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "view 2: the object is nowhere in its silhouette");
  }
}

// A square of known pixels, by hand: a pixel is inside where its centre is; a triangle with a
// corner far outside the frame (or behind it) costs no out-of-range write.
TEST(Placement, TheSilhouetteCoversThePixelsWhoseCentresItHolds) {
  gonio::geometry::PinholeCamera cam;
  cam.width = 40;
  cam.height = 30;
  cam.fx = cam.fy = 100.0;
  cam.cx = 20.0;
  cam.cy = 15.0;
  cam.translation = Eigen::Vector3d(0, 0, 1);  // the object frame's origin 1 m ahead
  // A square from pixel coordinates (10.2, 5.2) to (17.7, 12.7) at z = 0: centres 10.5 ... 17.5.
  gonio::geometry::Mesh square;
  for (auto [u, v] : {std::pair{10.2, 5.2}, {17.7, 5.2}, {17.7, 12.7}, {10.2, 12.7}})
    square.positions.emplace_back((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 0.0);
  square.triangles = {{0, 1, 2}, {0, 2, 3}};
  const auto mask = gonio::fit::silhouette_of(square, Eigen::Vector3d::Zero(), cam);
  int n = 0;
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      const bool in = x >= 10 && x <= 17 && y >= 5 && y <= 12;
      EXPECT_EQ(mask[y * cam.width + x], in ? 1 : 0) << x << " " << y;
      n += mask[y * cam.width + x];
    }
  EXPECT_EQ(n, 64);
  // Corners projecting 1e12 pixels out: the part in the frame is filled, nothing beyond it.
  gonio::geometry::Mesh huge;
  huge.positions = {{-1e10, -1e10, 0}, {1e10, -1e10, 0}, {0, 1e10, 0}};
  huge.triangles = {{0, 1, 2}};
  const auto all = gonio::fit::silhouette_of(huge, Eigen::Vector3d::Zero(), cam);
  EXPECT_EQ(std::count(all.begin(), all.end(), 1), cam.width * cam.height);
  // A corner behind the camera: the triangle is left out.
  huge.positions[2] = {0, 0, -2};
  const auto none = gonio::fit::silhouette_of(huge, Eigen::Vector3d::Zero(), cam);
  EXPECT_EQ(std::count(none.begin(), none.end(), 1), 0);
}

TEST(Placement, OtsuTellsTheObjectFromADarkNoisyBackground) {
  // A bright disc (with a dim limb) on noise around zero, some of it negative.
  const int w = 64, h = 48;
  std::vector<float> img(w * h);
  std::size_t inside = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double r = std::hypot(x + 0.5 - 32, y + 0.5 - 24) / 15.0;
      const float noise = 0.01f * float(((x * 7919 + y * 104729) % 201) - 100) / 100.0f;
      img[y * w + x] = r < 1 ? float(100.0 * std::sqrt(1 - r * r)) + noise : noise;
      inside += r < 1;
    }
  const auto mask = gonio::fit::silhouette_mask(img);
  std::size_t agree = 0, found = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool in = std::hypot(x + 0.5 - 32, y + 0.5 - 24) < 15.0;
      agree += mask[y * w + x] == in;
      found += mask[y * w + x];
    }
  EXPECT_EQ(agree, img.size());
  EXPECT_EQ(found, inside);
  // Clipped pixels (+inf) are object, NaN background.
  img[0] = std::numeric_limits<float>::infinity();
  img[1] = std::numeric_limits<float>::quiet_NaN();
  const auto marked = gonio::fit::silhouette_mask(img);
  EXPECT_EQ(marked[0], 1);
  EXPECT_EQ(marked[1], 0);
  EXPECT_THROW(gonio::fit::silhouette_mask(std::vector<float>(16, 0.0f)), std::invalid_argument);
  EXPECT_THROW(gonio::fit::silhouette_mask(std::vector<float>(16, 2.0f)), std::invalid_argument);
}
