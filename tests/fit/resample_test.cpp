// Resampling a frame into the atlas: the lookup between pixel centres, against a radiance known
// everywhere on a flat patch.

#include "gonio/fit/resample.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>

#include <gtest/gtest.h>

namespace gonio::fit {
namespace {

// A camera above the plane z = 0, a 64 x 64 frame of it, and texels at quarter-pixel steps
// across its middle.
struct FlatPatch {
  static constexpr int kSize = 64;
  ViewGeometry view;
  double footprint;  // plane units per pixel
  std::vector<geometry::Texel> texels;

  FlatPatch() {
    view.camera = geometry::PinholeCamera::looking_at({0.0, 0.0, 3.0}, 20.0 * std::numbers::pi / 180, kSize, kSize);
    view.light = {0.5, 0.4, 3.0};
    footprint = 2 * 3.0 * std::tan(10.0 * std::numbers::pi / 180) / kSize;
    for (int j = -12; j <= 12; ++j)
      for (int i = -12; i <= 12; ++i) {
        geometry::Texel t;
        t.position = {i * footprint / 4, j * footprint / 4, 0.0};
        t.normal = Eigen::Vector3d::UnitZ();
        t.tangent = Eigen::Vector3d::UnitX();
        t.bitangent = Eigen::Vector3d::UnitY();
        texels.push_back(t);
      }
  }
  // The frame of a radiance given per pixel centre's point on the plane (or per pixel).
  RadianceImage frame(const std::function<double(const Eigen::Vector3d&, int, int)>& radiance) const {
    RadianceImage image;
    image.width = image.height = kSize;
    for (int y = 0; y < kSize; ++y)
      for (int x = 0; x < kSize; ++x) {
        const Eigen::Vector3d c = view.camera.centre(), d = view.camera.ray(x + 0.5, y + 0.5);
        image.values.push_back(static_cast<float>(radiance(c - c.z() / d.z() * d, x, y)));
        image.valid.push_back(1);
      }
    return image;
  }
  // A sample's radiance again (its BRDF value times the irradiance).
  double radiance_of(const Sample& s) const {
    const Eigen::Vector3d to_light = view.light - texels[s.texel].position;
    return s.value[0] * view.intensity * to_light.normalized().z() / to_light.squaredNorm();
  }
  std::vector<Sample> resample(const RadianceImage& image, bool cubic, double lookup_tolerance = 0.1) const {
    ResampleOptions o;
    o.cubic = cubic;
    o.lookup_tolerance = lookup_tolerance;
    return resample_view(texels, geometry::UnoccludedVisibility(texels), view, image, o);
  }
};

// A highlight 1.5 pixels wide (its standard deviation) on a diffuse plane.
TEST(Resample, ACubicLookupKeepsTheHeightOfAHighlightAFewPixelsWide) {
  const FlatPatch patch;
  const double sigma = 1.5 * patch.footprint;
  auto radiance = [&](const Eigen::Vector3d& p) {
    return 1.0 + 200.0 * std::exp(-(p.x() * p.x() + p.y() * p.y()) / (2 * sigma * sigma));
  };
  const RadianceImage image = patch.frame([&](const Eigen::Vector3d& p, int, int) { return radiance(p); });
  auto worst_error = [&](bool cubic) {
    const auto samples = patch.resample(image, cubic);
    EXPECT_EQ(samples.size(), patch.texels.size());
    double worst = 0;
    for (const Sample& s : samples)
      worst = std::max(worst, std::abs(patch.radiance_of(s) / radiance(patch.texels[s.texel].position) - 1));
    return worst;
  };
  const double linear = worst_error(false), cubic = worst_error(true);
  std::printf("worst relative error of a sample: bilinear %.4f, Catmull-Rom %.4f\n", linear, cubic);
  // Measured: bilinear 0.279, Catmull-Rom 0.039.
  EXPECT_GT(linear, 0.2);
  EXPECT_LT(cubic, 0.05);
}

// One pixel 10,000 times its neighbours: beside it the cubic's negative weights would make the
// radiance negative (a dropped sample) or too low; it stays at least its nearest pixels' least.
TEST(Resample, ACubicLookupNeverDipsBelowItsNearestPixels) {
  const FlatPatch patch;
  const RadianceImage image =
      patch.frame([](const Eigen::Vector3d&, int x, int y) { return x == 32 && y == 32 ? 1e4 : 1.0; });
  const auto samples = patch.resample(image, true);
  ASSERT_EQ(samples.size(), patch.texels.size());
  double least = 1e300, most = 0;
  for (const Sample& s : samples) {
    least = std::min(least, patch.radiance_of(s));
    most = std::max(most, patch.radiance_of(s));
  }
  EXPECT_NEAR(least, 1.0, 1e-6);
  EXPECT_GT(most, 1e3);  // the lookups next to the spike do see it
}

// A material's border, a step from 1 to 0.2 across a column: the cubic's outer pixels reach
// across it where the nearest four do not, and its overshoot (up to 7 % of the step) would make a
// sample of one material partly the other's. Kept in shape, every lookup whose nearest four lie
// on one side gives that side exactly.
TEST(Resample, ALookupBesideAStepTakesNothingFromAcrossIt) {
  const FlatPatch patch;
  const RadianceImage image = patch.frame([](const Eigen::Vector3d&, int x, int) { return x < 33 ? 1.0 : 0.2; });
  const auto samples = patch.resample(image, true, 0.0);
  ASSERT_EQ(samples.size(), patch.texels.size());
  int one_side = 0;
  double worst = 0;
  for (const Sample& s : samples) {
    Eigen::Vector2d px;
    ASSERT_TRUE(patch.view.camera.project(patch.texels[s.texel].position, px));
    const int x0 = static_cast<int>(std::floor(px.x() - 0.5));
    if (x0 + 1 < 33 || x0 >= 33) {  // the nearest four on one side
      ++one_side;
      worst = std::max(worst, std::abs(patch.radiance_of(s) - (x0 < 33 ? 1.0 : 0.2)));
    }
  }
  std::printf("%d lookups with their nearest four on one side: worst error %.2e\n", one_side, worst);
  EXPECT_GT(one_side, 400);
  EXPECT_LT(worst, 1e-6);
}

// On the same highlight, the lookups that err most count least: a sample's weight falls where
// the cubic and bilinear lookups part, and the weighted error (its spread and its mean) is less.
TEST(Resample, UncertainLookupsCountLess) {
  const FlatPatch patch;
  const double sigma = 1.5 * patch.footprint;
  auto radiance = [&](const Eigen::Vector3d& p) {
    return 1.0 + 200.0 * std::exp(-(p.x() * p.x() + p.y() * p.y()) / (2 * sigma * sigma));
  };
  const RadianceImage image = patch.frame([&](const Eigen::Vector3d& p, int, int) { return radiance(p); });
  const auto full = patch.resample(image, true, 0.0), weighed = patch.resample(image, true, 0.1);
  ASSERT_EQ(full.size(), weighed.size());
  double least = 1.0, bias_full = 0, bias_weighed = 0, err_full = 0, err_weighed = 0, w_full = 0, w_weighed = 0;
  for (std::size_t k = 0; k < full.size(); ++k) {
    const double cosines =
        patch.texels[full[k].texel].normal.dot(
            (patch.view.camera.centre() - patch.texels[full[k].texel].position).normalized()) *
        patch.texels[full[k].texel].normal.dot((patch.view.light - patch.texels[full[k].texel].position).normalized());
    EXPECT_NEAR(full[k].weight, cosines, 1e-6);        // tolerance 0: cos(theta_i) cos(theta_o) alone
    EXPECT_EQ(full[k].value[0], weighed[k].value[0]);  // the value is the same; only its weight
    EXPECT_LE(weighed[k].weight, full[k].weight * (1 + 1e-6));
    least = std::min(least, double(weighed[k].weight / full[k].weight));
    const double e = patch.radiance_of(full[k]) / radiance(patch.texels[full[k].texel].position) - 1;
    bias_full += full[k].weight * e;
    bias_weighed += weighed[k].weight * e;
    err_full += full[k].weight * e * e;
    err_weighed += weighed[k].weight * e * e;
    w_full += full[k].weight;
    w_weighed += weighed[k].weight;
  }
  const double rms_full = std::sqrt(err_full / w_full), rms_weighed = std::sqrt(err_weighed / w_weighed);
  bias_full /= w_full;
  bias_weighed /= w_weighed;
  std::printf("least weight share %.3f; weighted RMS error %.4f, unweighted %.4f; mean error %.5f, unweighted %.5f\n",
              least, rms_weighed, rms_full, bias_weighed, bias_full);
  // Measured: the least share 0.158; RMS 0.0139 against 0.0158, mean 0.0059 against 0.0078.
  EXPECT_LT(least, 0.5);  // the peak's worst lookups count less than half
  EXPECT_LT(rms_weighed, 0.92 * rms_full);
  EXPECT_LT(std::abs(bias_weighed), 0.8 * std::abs(bias_full));
  ResampleOptions bad;
  bad.lookup_tolerance = -1;
  EXPECT_EQ(bad.validate(), "lookup_tolerance must be a finite number >= 0");
}

}  // namespace
}  // namespace gonio::fit
