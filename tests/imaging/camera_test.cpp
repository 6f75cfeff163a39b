// The Aravis camera driver against the virtual camera over real GigE Vision on loopback.

#include <unistd.h>

#include <chrono>
#include <cmath>

#include <gtest/gtest.h>

#include "gonio/imaging/camera.h"
#include "gonio/sim/virtual_gige_camera.h"

namespace gonio::drivers {
namespace {

// A known scene: a ramp scaled by exposure (ms) and gain, clipped at full scale.
std::uint16_t expected(int x, int y, double exposure, double gain, int bits) {
  const double v = (x + 3 * y + 7) * exposure * 1e3 * (1.0 + gain);
  return static_cast<std::uint16_t>(std::min<double>(std::lround(v), (1 << bits) - 1));
}

// Colour frames carry the ramp in every value, plus the channel (0, 1, 2) for RGB.
std::uint16_t expected(int x, int y, int c, double exposure, double gain, PixelFormat format) {
  const int top = (1 << bits_per_value(format)) - 1;
  return static_cast<std::uint16_t>(std::min(expected(x, y, exposure, gain, 16) + c, top));
}

sim::FrameSource scene() {
  return [](int w, int h, double exposure, double gain, PixelFormat format, std::uint16_t* out) {
    const int ch = channels(format);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        for (int c = 0; c < ch; ++c) out[(y * w + x) * ch + c] = expected(x, y, c, exposure, gain, format);
  };
}

std::string serial() {
  return "GONIO" + std::to_string(getpid());
}

TEST(AravisCamera, CapturesWhatTheVirtualCameraServes) {
  sim::VirtualGigECamera virtual_camera(serial(), scene());
  auto camera = open_aravis_camera(virtual_camera.aravis_id());
  EXPECT_EQ(camera->id(), virtual_camera.aravis_id());
  camera->set_region({0, 0, 64, 48});
  camera->set_format(PixelFormat::mono16);
  camera->set_exposure(0.004);
  camera->set_gain(2);
  const Frame f = camera->capture(2.0);
  ASSERT_EQ(f.width, 64);
  ASSERT_EQ(f.height, 48);
  EXPECT_DOUBLE_EQ(f.exposure, 0.004);
  EXPECT_DOUBLE_EQ(f.gain, 2.0);
  int wrong = 0;
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x) wrong += f.pixels[y * 64 + x] != expected(x, y, 0.004, 2.0, 16);
  EXPECT_EQ(wrong, 0);

  // A shorter exposure, 8 bits: the frame follows the settings.
  camera->set_format(PixelFormat::mono8);
  camera->set_exposure(0.001);
  const Frame g = camera->capture(2.0);
  EXPECT_EQ(g.format, PixelFormat::mono8);
  EXPECT_EQ(g.pixels[10 * 64 + 5], expected(5, 10, 0.001, 2.0, 8));
  EXPECT_EQ(g.pixels[47 * 64 + 63], 255);  // clipped at full scale
  EXPECT_GT(g.frame_id, f.frame_id);
}

TEST(AravisCamera, TimesOutWhenFramesStopAndRecoversAfterReconnect) {
  sim::VirtualGigECamera virtual_camera(serial(), scene());
  auto camera = open_aravis_camera(virtual_camera.aravis_id());
  camera->set_region({0, 0, 32, 32});
  camera->set_exposure(0.002);
  camera->set_gain(0);
  ASSERT_EQ(camera->capture(2.0).width, 32);
  virtual_camera.unplug();
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_THROW(camera->capture(0.5), CameraError);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 5.0);
  virtual_camera.plug_in();
  camera->reconnect();
  const Frame f = camera->capture(2.0);
  EXPECT_EQ(f.width, 32);
  EXPECT_EQ(f.pixels[5 * 32 + 4], expected(4, 5, 0.002, 0.0, 16));
}

TEST(AravisCamera, RefusesBadSettingsAndUnknownCameras) {
  EXPECT_THROW(open_aravis_camera("Nobody-Nothing-0000"), CameraError);
  sim::VirtualGigECamera virtual_camera(serial(), scene());
  auto camera = open_aravis_camera(virtual_camera.aravis_id());
  EXPECT_THROW(camera->set_exposure(-1), CameraError);
  EXPECT_THROW(camera->set_exposure(NAN), CameraError);
  EXPECT_THROW(camera->set_gain(INFINITY), CameraError);
  // A format the camera does not offer is refused by name, with what it does offer.
  try {
    camera->set_format(PixelFormat::bayer_rg16);
    FAIL() << "accepted BayerRG16";
  } catch (const CameraError& e) {
    EXPECT_NE(
        std::string(e.what()).find("offers BayerBG8, BayerGB8, BayerGR8, BayerRG8, Mono8, RGB8, Mono16; not BayerRG16"),
        std::string::npos)
        << e.what();
  }
}

TEST(AravisCamera, DeliversTheMosaicAndRgbFormatsOnOffer) {
  sim::VirtualGigECamera virtual_camera(serial(), scene());
  auto camera = open_aravis_camera(virtual_camera.aravis_id());
  camera->set_region({0, 0, 40, 30});
  camera->set_exposure(0.002);
  camera->set_gain(0);
  for (PixelFormat f : {PixelFormat::bayer_rg8, PixelFormat::bayer_gr8, PixelFormat::bayer_gb8, PixelFormat::bayer_bg8,
                        PixelFormat::rgb8}) {
    camera->set_format(f);
    const Frame frame = camera->capture(2.0);
    EXPECT_EQ(frame.format, f);
    const int ch = channels(f);
    ASSERT_EQ(frame.pixels.size(), 40u * 30u * ch) << to_string(f);
    int wrong = 0;
    for (int y = 0; y < 30; ++y)
      for (int x = 0; x < 40; ++x)
        for (int c = 0; c < ch; ++c) wrong += frame.pixels[(y * 40 + x) * ch + c] != expected(x, y, c, 0.002, 0.0, f);
    EXPECT_EQ(wrong, 0) << to_string(f);
  }
}

}  // namespace
}  // namespace gonio::drivers
