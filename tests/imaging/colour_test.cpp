// Pixel formats and demosaicing.

#include <gtest/gtest.h>

#include "gonio/imaging/colour.h"

namespace gonio::drivers {
namespace {

constexpr PixelFormat kMosaics[] = {PixelFormat::bayer_rg8,  PixelFormat::bayer_gr8,  PixelFormat::bayer_gb8,
                                    PixelFormat::bayer_bg8,  PixelFormat::bayer_rg16, PixelFormat::bayer_gr16,
                                    PixelFormat::bayer_gb16, PixelFormat::bayer_bg16};

TEST(PixelFormat, NamesDepthsChannelsAndMosaicColours) {
  int named = 0;
  for (const char* name : {"Mono8", "Mono16", "BayerRG8", "BayerGR8", "BayerGB8", "BayerBG8", "BayerRG16", "BayerGR16",
                           "BayerGB16", "BayerBG16", "RGB8", "RGB16"}) {
    const auto f = pixel_format_named(name);
    ASSERT_TRUE(f) << name;
    EXPECT_STREQ(to_string(*f), name);
    EXPECT_EQ(bits_per_value(*f), std::string(name).ends_with("16") ? 16 : 8) << name;
    EXPECT_EQ(channels(*f), std::string(name).starts_with("RGB") ? 3 : 1) << name;
    EXPECT_EQ(is_bayer(*f), std::string(name).starts_with("Bayer")) << name;
    ++named;
  }
  EXPECT_EQ(named, 12);
  EXPECT_FALSE(pixel_format_named("YUV422_8"));
  EXPECT_FALSE(pixel_format_named("mono8"));
  // The name reads the top-left 2 x 2 cell: R G / G B for RG, and so on; the cell repeats.
  const std::pair<PixelFormat, const char*> cells[] = {{PixelFormat::bayer_rg8, "RGGB"},
                                                       {PixelFormat::bayer_gr16, "GRBG"},
                                                       {PixelFormat::bayer_gb8, "GBRG"},
                                                       {PixelFormat::bayer_bg16, "BGGR"}};
  for (const auto& [f, cell] : cells)
    for (int y = 0; y < 6; ++y)
      for (int x = 0; x < 6; ++x)
        EXPECT_EQ("RGB"[bayer_colour(f, x, y)], cell[(y % 2) * 2 + x % 2]) << to_string(f) << " " << x << "," << y;
}

// A mosaic of a scene given per colour as a function of position.
template <class F>
std::vector<float> mosaic_of(PixelFormat f, int w, int h, F scene) {
  std::vector<float> m(static_cast<std::size_t>(w) * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) m[y * w + x] = scene(bayer_colour(f, x, y), x, y);
  return m;
}

TEST(Demosaic, RecoversUniformColoursEverywhereAndLinearRampsInside) {
  const int w = 9, h = 7;  // odd sizes: edges of both parities
  for (PixelFormat f : kMosaics) {
    const float flat[3] = {100, 50, 10};
    auto rgb = demosaic(mosaic_of(f, w, h, [&](int c, int, int) { return flat[c]; }), w, h, f);
    ASSERT_EQ(rgb.size(), static_cast<std::size_t>(w * h * 3));
    for (std::size_t i = 0; i < rgb.size(); ++i) ASSERT_FLOAT_EQ(rgb[i], flat[i % 3]) << to_string(f) << " value " << i;
    // Bilinear interpolation is exact for a scene linear in x and y, away from the mirrored edges.
    auto ramp = [](int c, int x, int y) { return static_cast<float>(10 * c + 3 * x + 7 * y + 1); };
    rgb = demosaic(mosaic_of(f, w, h, ramp), w, h, f);
    for (int y = 1; y < h - 1; ++y)
      for (int x = 1; x < w - 1; ++x)
        for (int c = 0; c < 3; ++c) ASSERT_NEAR(rgb[(y * w + x) * 3 + c], ramp(c, x, y), 1e-4) << to_string(f);
  }
  EXPECT_THROW(demosaic(std::vector<float>(12), 4, 3, PixelFormat::mono16), CameraError);
  EXPECT_THROW(demosaic(std::vector<float>(11), 4, 3, PixelFormat::bayer_rg8), CameraError);
}

TEST(Demosaic, TurnsFramesIntoRgbOfTheSameDepth) {
  Frame f;
  f.width = 4;
  f.height = 2;
  f.format = PixelFormat::bayer_gb16;
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 4; ++x)
      f.pixels.push_back(static_cast<std::uint16_t>(1000 * (bayer_colour(f.format, x, y) + 1)));
  const Frame rgb = to_rgb(f);
  EXPECT_EQ(rgb.format, PixelFormat::rgb16);
  ASSERT_EQ(rgb.pixels.size(), 24u);
  for (std::size_t i = 0; i < 24; ++i) EXPECT_EQ(rgb.pixels[i], 1000 * (i % 3 + 1));
  Frame grey;
  grey.width = 2;
  grey.height = 1;
  grey.format = PixelFormat::mono8;
  grey.pixels = {7, 200};
  EXPECT_EQ(to_rgb(grey).pixels, (std::vector<std::uint16_t>{7, 7, 7, 200, 200, 200}));
  EXPECT_EQ(to_rgb(grey).format, PixelFormat::rgb8);
}

}  // namespace
}  // namespace gonio::drivers
