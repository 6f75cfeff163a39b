// Resampling a frame into the atlas: the lookup between pixel centres, against a radiance known
// everywhere on a flat patch.

#include "gonio/planner/resample.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

namespace gonio::planner {
namespace {

// A highlight 1.5 pixels wide (its standard deviation) on a diffuse plane z = 0, seen from
// above: texels at every fraction of a pixel across it.
TEST(Resample, ACubicLookupKeepsTheHeightOfAHighlightAFewPixelsWide) {
  const int size = 64;
  ViewGeometry view;
  view.camera = PinholeCamera::looking_at({0.0, 0.0, 3.0}, 20.0 * std::numbers::pi / 180, size, size);
  view.light = {0.5, 0.4, 3.0};
  const double footprint = 2 * 3.0 * std::tan(10.0 * std::numbers::pi / 180) / size;  // plane units per pixel
  const double sigma = 1.5 * footprint;
  auto radiance = [&](const Eigen::Vector3d& p) { return 1.0 + 200.0 * std::exp(-(p.x() * p.x() + p.y() * p.y()) / (2 * sigma * sigma)); };
  RadianceImage image;
  image.width = image.height = size;
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      const Eigen::Vector3d c = view.camera.centre(), d = view.camera.ray(x + 0.5, y + 0.5);
      image.values.push_back(static_cast<float>(radiance(c - c.z() / d.z() * d)));
      image.valid.push_back(1);
    }
  std::vector<Texel> texels;
  for (int j = -12; j <= 12; ++j)
    for (int i = -12; i <= 12; ++i) {
      Texel t;
      t.position = {i * footprint / 4, j * footprint / 4, 0.0};  // quarter-pixel steps across the peak
      t.normal = Eigen::Vector3d::UnitZ();
      t.tangent = Eigen::Vector3d::UnitX();
      t.bitangent = Eigen::Vector3d::UnitY();
      texels.push_back(t);
    }
  const UnoccludedVisibility visibility(texels);
  auto worst_error = [&](bool cubic) {
    ResampleOptions o;
    o.cubic = cubic;
    ResampleStats stats;
    const auto samples = resample_view(texels, visibility, view, image, o, &stats);
    EXPECT_EQ(samples.size(), texels.size());
    double worst = 0;
    for (const Sample& s : samples) {
      const Texel& t = texels[s.texel];
      const Eigen::Vector3d to_light = view.light - t.position;
      const double irradiance = view.intensity * to_light.normalized().z() / to_light.squaredNorm();
      worst = std::max(worst, std::abs(s.value[0] * irradiance / radiance(t.position) - 1));
    }
    return worst;
  };
  const double linear = worst_error(false), cubic = worst_error(true);
  std::printf("worst relative error of a sample: bilinear %.4f, Catmull-Rom %.4f\n", linear, cubic);
  // Measured: bilinear 0.279, Catmull-Rom 0.039.
  EXPECT_GT(linear, 0.2);
  EXPECT_LT(cubic, 0.05);
}

}  // namespace
}  // namespace gonio::planner
