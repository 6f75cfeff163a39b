// The virtual camera: its sensor model in numbers, and the whole path renderer -> sensor ->
// GigE Vision on loopback -> the Aravis driver.

#include "gonio/sim/virtual_camera.h"

#include <unistd.h>

#include <cmath>
#include <numbers>

#include <gtest/gtest.h>

#include "gonio/geometry/atlas.h"
#include "gonio/gpu/context.h"
#include "gonio/gpu/renderer.h"
#include "gonio/imaging/camera.h"
#include "gonio/sim/virtual_gige_camera.h"

namespace gonio::sim {
namespace {

SensorModel small_sensor() {
  SensorModel s;
  s.width = 64;
  s.height = 48;
  return s;
}

RadianceSource flat(float radiance) {
  return [radiance](int w, int h) { return std::vector<float>(static_cast<std::size_t>(w) * h, radiance); };
}

TEST(VirtualCamera, FollowsItsSensorModel) {
  VirtualCamera cam(small_sensor(), flat(0.5f));
  cam.set_exposure(0.4);  // 4000 photo-electrons
  const drivers::Frame f = cam.capture(1.0);
  ASSERT_EQ(f.pixels.size(), 64u * 48u);
  double mean = 0, var = 0;
  for (auto v : f.pixels) mean += v;
  mean /= f.pixels.size();
  for (auto v : f.pixels) var += (v - mean) * (v - mean);
  var /= f.pixels.size() - 1;
  const SensorModel& s = cam.sensor();
  const double k = 4095.0 / s.full_well;  // counts per electron at 0 dB
  const double electrons = 0.5 * s.electrons_per_radiance_second * 0.4 + s.dark_current * 0.4;
  EXPECT_NEAR(mean, cam.expected_counts(0.5), 0.005 * mean);
  EXPECT_NEAR(mean, s.black_level + k * electrons, 0.005 * mean);
  // Shot + read noise (+ quantisation), within the scatter of a 3072-pixel estimate.
  const double model = k * k * (electrons + s.read_noise * s.read_noise) + 1.0 / 12;
  EXPECT_NEAR(var, model, 0.1 * model);
  // 6 dB doubles the signal above black.
  cam.set_gain(20 * std::log10(2.0));
  EXPECT_NEAR(cam.expected_counts(0.5) - s.black_level, 2 * (mean - s.black_level), 0.01 * mean);
}

// Colour frames of a grey scene: each value as bright as its colour filter passes.
TEST(VirtualCamera, ShootsMosaicsAndRgbThroughItsColourFilters) {
  VirtualCamera cam(small_sensor(), flat(0.5f));
  cam.set_exposure(0.4);
  for (auto format : {drivers::PixelFormat::bayer_gr16, drivers::PixelFormat::rgb16, drivers::PixelFormat::bayer_bg8}) {
    cam.set_format(format);
    const drivers::Frame f = cam.capture(1.0);
    const int ch = drivers::channels(format);
    ASSERT_EQ(f.pixels.size(), 64u * 48u * ch) << drivers::to_string(format);
    double sum[3] = {0, 0, 0};
    int n[3] = {0, 0, 0};
    for (int y = 0; y < 48; ++y)
      for (int x = 0; x < 64; ++x)
        for (int c = 0; c < ch; ++c) {
          const int colour = ch == 3 ? c : drivers::bayer_colour(format, x, y);
          sum[colour] += f.pixels[(y * 64 + x) * ch + c];
          ++n[colour];
        }
    const double scale = drivers::bits_per_value(format) == 8 ? 255.0 / 4095.0 : 1.0;
    for (int c = 0; c < 3; ++c) {
      const double expected = scale * cam.expected_counts(0.5, c);
      EXPECT_NEAR(sum[c] / n[c], expected, 0.01 * expected + 0.5) << drivers::to_string(format) << " colour " << c;
    }
    EXPECT_LT(sum[0] / n[0], 0.6 * sum[1] / n[1]);  // red passes 0.45 of green's light
  }
}

TEST(VirtualCamera, SaturatesAndIsReproducible) {
  VirtualCamera bright(small_sensor(), flat(1e4f));
  bright.set_exposure(0.1);
  for (auto v : bright.capture(1.0).pixels) EXPECT_EQ(v, 4095);
  SensorModel other = small_sensor();
  other.seed = 2;
  VirtualCamera a(small_sensor(), flat(0.3f)), b(small_sensor(), flat(0.3f)), c(other, flat(0.3f));
  const auto fa = a.capture(1.0), fb = b.capture(1.0), fc = c.capture(1.0);
  EXPECT_EQ(fa.pixels, fb.pixels);
  EXPECT_NE(fa.pixels, fc.pixels);
  a.set_region({8, 4, 16, 8});
  EXPECT_EQ(a.capture(1.0).pixels.size(), 16u * 8u);
  EXPECT_THROW(a.set_region({60, 0, 16, 8}), drivers::CameraError);
  EXPECT_THROW(a.set_exposure(0), drivers::CameraError);
}

// Renderer -> sensor -> GigE Vision -> Aravis: the captured frame is the rendered image through
// the noise model.
TEST(VirtualCamera, ServesTheRenderedViewOverGigEVision) {
  try {
    gpu::GlContext::create();
  } catch (const gpu::GpuError& e) {
    GTEST_SKIP() << "no GL context: " << e.what();
  }
  geometry::Mesh sphere = geometry::make_sphere(4);
  const auto atlas = geometry::build_atlas(sphere, {.resolution = 128});
  gpu::Renderer renderer(sphere, atlas);
  const double beta[4] = {0.4, -0.8, 0.8, 15.0};
  renderer.set_uniform_parameters(beta);
  const SensorModel s = small_sensor();
  const auto pose = gpu::PinholeCamera::looking_at({0.3, -3.0, 0.6}, 40.0 * std::numbers::pi / 180, s.width, s.height);
  // Rendered once here: GL is bound to this thread, frames are served from Aravis's.
  const std::vector<float> radiance = renderer.render(pose, {{1.5, -2.0, 2.0}, 10.0}).radiance;
  VirtualCamera sensor(s, [&](int, int) { return radiance; });
  VirtualGigECamera gige("GONIOR" + std::to_string(getpid()), [&](int w, int h, double exposure, double gain,
                                                                  drivers::PixelFormat format, std::uint16_t* out) {
    ASSERT_EQ(w * h, s.width * s.height);
    sensor.set_format(format);
    sensor.set_exposure(exposure);
    sensor.set_gain(gain);
    const auto frame = sensor.capture(1.0);
    std::copy(frame.pixels.begin(), frame.pixels.end(), out);
  });
  auto camera = drivers::open_aravis_camera(gige.aravis_id());
  camera->set_region({0, 0, s.width, s.height});
  camera->set_format(drivers::PixelFormat::mono16);
  camera->set_exposure(0.05);
  camera->set_gain(0);
  const drivers::Frame f = camera->capture(2.0);
  ASSERT_EQ(f.pixels.size(), radiance.size());
  sensor.set_exposure(0.05);
  sensor.set_gain(0);
  const double k = 4095.0 / s.full_well;
  int lit = 0, outliers = 0;
  for (std::size_t i = 0; i < radiance.size(); ++i) {
    const double mean = sensor.expected_counts(radiance[i]);
    const double electrons = (mean - s.black_level) / k;
    const double sigma = std::sqrt(k * k * (electrons + s.read_noise * s.read_noise) + 0.25);
    lit += radiance[i] > 0.05;
    outliers += std::abs(f.pixels[i] - std::min(mean, 4095.0)) > 5 * sigma;
  }
  EXPECT_GT(lit, 300);
  EXPECT_EQ(outliers, 0);
}

}  // namespace
}  // namespace gonio::sim
