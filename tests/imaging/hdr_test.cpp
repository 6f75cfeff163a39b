// HDR merge of synthetic brackets: a known radiance field through a linear sensor with shot and
// read noise, dark offset and hot pixels.

#include "gonio/imaging/hdr.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace gonio::drivers {
namespace {

constexpr int kW = 96, kH = 64;

// Radiance (counts/s) spanning four decades, left to right, with some texture.
double radiance(int x, int y) {
  return 1e3 * std::pow(10.0, 4.0 * x / (kW - 1)) * (1.0 + 0.2 * std::sin(0.7 * y));
}

struct Sensor {
  std::mt19937_64 rng{2024};
  double offset = 60.0, read_noise = 2.0;
  bool shot_noise = true;
  std::vector<std::pair<int, int>> hot = {{5, 5}, {40, 20}, {90, 60}};

  double normal() {  // Box-Muller, deterministic across standard libraries
    const double u1 = (static_cast<double>(rng() >> 11) + 0.5) * 0x1.0p-53,
                 u2 = static_cast<double>(rng() >> 11) * 0x1.0p-53;
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
  }
  Frame frame(double exposure, bool dark) {
    Frame f;
    f.width = kW;
    f.height = kH;
    f.exposure = exposure;
    f.pixels.resize(kW * kH);
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        double signal = dark ? 0.0 : radiance(x, y) * exposure;
        if (shot_noise) signal += std::sqrt(signal) * normal();
        for (auto [hx, hy] : hot)
          if (hx == x && hy == y) signal += 20000;
        const double v = std::round(offset + signal + read_noise * normal());
        f.pixels[y * kW + x] = static_cast<std::uint16_t>(std::clamp(v, 0.0, 65535.0));
      }
    return f;
  }
};

struct Recovery {
  int valid = 0, hot = 0, within_2 = 0;
  double worst = 0;
};

Recovery merge_and_compare(Sensor& s) {
  HdrOptions o;
  const auto exposures = choose_exposures(1e3 * 0.8, 1e7 * 1.2, 65535, o, 12, 1e-5, 100.0);
  EXPECT_GE(exposures.size(), 3u);
  EXPECT_LE(exposures.size(), 12u);
  std::vector<Frame> bracket, darks;
  for (double e : exposures) {
    bracket.push_back(s.frame(e, false));
    darks.push_back(s.frame(e, true));
  }
  const HdrImage img = merge_bracket(bracket, darks, o);
  Recovery r;
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      const std::size_t i = y * kW + x;
      r.hot += (img.flags[i] & kHdrHot) != 0;
      if (!(img.flags[i] & kHdrValid)) continue;
      ++r.valid;
      const double rel = std::abs(img.radiance[i] - radiance(x, y)) / radiance(x, y);
      r.worst = std::max(r.worst, rel);
      r.within_2 += rel <= 0.02;
    }
  return r;
}

TEST(Hdr, RecoversAKnownRadianceWhereValid) {
  // Read noise and quantisation only: the merge itself is exact to well under 2 %.
  Sensor quiet;
  quiet.shot_noise = false;
  const Recovery q = merge_and_compare(quiet);
  EXPECT_EQ(q.hot, 3);
  EXPECT_EQ(q.valid, kW * kH - 3);  // the exposure set covers the whole range
  EXPECT_LT(q.worst, 0.005);
  // With shot noise the error is statistical: a pixel is at least 40 % of full scale in some
  // frame (sigma <= 0.6 %), so 2 % is a 3-sigma bound.
  Sensor noisy;
  const Recovery r = merge_and_compare(noisy);
  EXPECT_EQ(r.valid, kW * kH - 3);
  EXPECT_GE(r.within_2, r.valid * 999 / 1000) << "worst " << r.worst;
  EXPECT_LT(r.worst, 0.03);
}

TEST(Hdr, FlagsWhatNoExposureCaught) {
  HdrOptions o;
  Sensor s;
  s.hot.clear();
  // One short exposure: the dark end drowns, the bright end clips.
  std::vector<Frame> bracket = {s.frame(0.00008, false)};
  std::vector<Frame> darks = {s.frame(0.00008, true)};
  for (int x = 90; x < kW; ++x) bracket[0].pixels[10 * kW + x] = 65535;
  const HdrImage img = merge_bracket(bracket, darks, o);
  EXPECT_EQ(img.flags[10 * kW + 0], kHdrUnderExposed);
  EXPECT_EQ(img.flags[10 * kW + 95], kHdrSaturated);
  EXPECT_EQ(img.radiance[10 * kW + 95], 0.0f);
  EXPECT_EQ(img.flags[10 * kW + 70], kHdrValid);
}

TEST(Hdr, RefusesWhatCannotBeMerged) {
  HdrOptions o;
  Sensor s;
  EXPECT_THROW(merge_bracket({}, {}, o), CameraError);
  std::vector<Frame> mixed = {s.frame(0.01, false), s.frame(0.02, false)};
  mixed[1].width = 10;
  EXPECT_THROW(merge_bracket(mixed, {}, o), CameraError);
  try {
    choose_exposures(1.0, 1e9, 65535, o, 5, 1e-6, 10.0);
    FAIL() << "no error";
  } catch (const CameraError& e) {
    EXPECT_NE(std::string(e.what()).find("more than the 5 allowed"), std::string::npos) << e.what();
  }
  EXPECT_THROW(choose_exposures(0.0, 10.0, 65535, o, 5, 1e-6, 10.0), CameraError);
}

}  // namespace
}  // namespace gonio::drivers

namespace gonio::drivers {
namespace {

// Colour brackets merge value by value: RGB interleaved and Bayer mosaics keep their layout.
TEST(Hdr, MergesColourFramesValueByValue) {
  const double L[3] = {4e4, 2e4, 5e3};  // counts per second behind the red, green, blue filters
  for (PixelFormat format : {PixelFormat::rgb16, PixelFormat::bayer_rg16}) {
    const int ch = channels(format);
    std::vector<Frame> bracket;
    for (double e : {0.01, 0.1, 1.0}) {
      Frame f;
      f.width = 8;
      f.height = 6;
      f.format = format;
      f.exposure = e;
      for (int y = 0; y < 6; ++y)
        for (int x = 0; x < 8; ++x)
          for (int c = 0; c < ch; ++c) {
            const int colour = ch == 3 ? c : bayer_colour(format, x, y);
            f.pixels.push_back(static_cast<std::uint16_t>(std::min(65535.0, std::round(L[colour] * e))));
          }
      bracket.push_back(f);
    }
    const HdrImage img = merge_bracket(bracket, {}, {});
    EXPECT_EQ(img.format, format);
    ASSERT_EQ(img.radiance.size(), 48u * ch);
    for (int y = 0; y < 6; ++y)
      for (int x = 0; x < 8; ++x)
        for (int c = 0; c < ch; ++c) {
          const std::size_t i = (y * 8 + x) * ch + c;
          const int colour = ch == 3 ? c : bayer_colour(format, x, y);
          ASSERT_TRUE(img.flags[i] & kHdrValid);
          EXPECT_NEAR(img.radiance[i], L[colour], 0.005 * L[colour]) << to_string(format);
        }
  }
}

}  // namespace
}  // namespace gonio::drivers

namespace gonio::drivers {
namespace {

// An 8-bit camera with a gamma of 2.2 (value = 255 (E / E_sat)^(1/2.2)), no noise: its
// response recovered from a bracket makes the merge proportional to the true radiance; taken
// as linear, the same bracket is not.
TEST(Hdr, ANonLinearCameraNeedsItsResponseCurve) {
  const int w = 64, h = 16;
  auto truth = [&](int x, int y) { return std::pow(10.0, 2.5 * x / (w - 1)) * (1.0 + 0.1 * (y % 4)); };
  auto shoot = [&](double exposure, PixelFormat format) {
    Frame f;
    f.width = w;
    f.height = h;
    f.format = format;
    f.exposure = exposure;
    const int ch = channels(format);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        for (int c = 0; c < ch; ++c) {
          const double e = std::min(1.0, truth(x, y) * (1.0 + 0.5 * c) * exposure / 400.0);
          f.pixels.push_back(static_cast<std::uint16_t>(std::lround(255.0 * std::pow(e, 1.0 / 2.2))));
        }
    return f;
  };
  for (PixelFormat format : {PixelFormat::mono8, PixelFormat::rgb8}) {
    std::vector<Frame> bracket;
    for (double e : {0.5, 2.0, 8.0, 32.0, 128.0}) bracket.push_back(shoot(e, format));
    HdrOptions o;
    o.floor = 3;
    o.response = calibrate_response(bracket);
    const int ch = channels(format);
    ASSERT_EQ(o.response.size(), 256u * ch);
    for (int c = 0; c < ch; ++c)
      for (int v = 1; v < 256; ++v) {
        EXPECT_GE(o.response[v * ch + c], o.response[(v - 1) * ch + c]) << "never falls";
        if (v < 200) {
          EXPECT_GT(o.response[v * ch + c], o.response[(v - 1) * ch + c]) << "rises where it is used";
        }
      }
    // Spread of log(recovered / true) over the valid values: a constant ratio is a right merge.
    auto spread = [&](const HdrImage& img) {
      double lo = 1e300, hi = -1e300;
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
          for (int c = 0; c < ch; ++c) {
            const std::size_t i = (y * w + x) * ch + c;
            if (!(img.flags[i] & kHdrValid)) continue;
            const double r = std::log(img.radiance[i] / (truth(x, y) * (1.0 + 0.5 * c)));
            lo = std::min(lo, r);
            hi = std::max(hi, r);
          }
      return std::exp(hi - lo) - 1.0;
    };
    const HdrImage curved = merge_bracket(bracket, {}, o);
    std::size_t valid = 0;
    for (auto f : curved.flags) valid += (f & kHdrValid) != 0;
    EXPECT_GT(valid, curved.flags.size() * 9 / 10);
    HdrOptions linear = o;
    linear.response.clear();
    const double with = spread(curved), without = spread(merge_bracket(bracket, {}, linear));
    RecordProperty(std::string("spread_") + to_string(format),
                   std::to_string(with) + " with the curve, " + std::to_string(without) + " without");
    EXPECT_LT(with, 0.06) << to_string(format);  // 3.2 % (Mono8), 4.3 % (RGB8) when written
    EXPECT_GT(without, 1.0) << to_string(format);
  }
  // The curve is for 8-bit frames; a 16-bit bracket is refused, as is a one-frame one.
  std::vector<Frame> deep{shoot(1.0, PixelFormat::mono8), shoot(4.0, PixelFormat::mono8)};
  for (auto& f : deep) f.format = PixelFormat::mono16;
  EXPECT_THROW(calibrate_response(deep), CameraError);
  std::vector<Frame> one{shoot(1.0, PixelFormat::mono8)};
  EXPECT_THROW(calibrate_response(one), CameraError);
  HdrOptions o;
  o.response.assign(256, 1.0f);
  EXPECT_THROW(merge_bracket(deep, {}, o), CameraError);
}

}  // namespace
}  // namespace gonio::drivers
