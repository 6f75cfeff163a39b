#include "gonio/sim/virtual_camera.h"

#include <cmath>
#include <numbers>

namespace gonio::sim {

namespace {
// Standard normal by Box-Muller from the generator's raw bits (the same everywhere).
double normal(std::mt19937_64& rng) {
  const double u1 = (static_cast<double>(rng() >> 11) + 0.5) * 0x1.0p-53;
  const double u2 = static_cast<double>(rng() >> 11) * 0x1.0p-53;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}
}  // namespace

VirtualCamera::VirtualCamera(SensorModel sensor, RadianceSource source)
    : s_(sensor), source_(std::move(source)), rng_(sensor.seed) {
  if (s_.width < 1 || s_.height < 1) throw drivers::CameraError("the virtual sensor needs a positive size");
  if (s_.bits < 8 || s_.bits > 16) throw drivers::CameraError("the virtual converter has 8 to 16 bits");
  region_ = {0, 0, s_.width, s_.height};
}

void VirtualCamera::set_exposure(double seconds) {
  if (!(seconds > 0) || !std::isfinite(seconds))
    throw drivers::CameraError("the exposure must be a positive number of seconds");
  exposure_ = seconds;
}

void VirtualCamera::set_gain(double db) {
  if (!std::isfinite(db) || db < 0 || db > 48) throw drivers::CameraError("the gain must lie in [0, 48] dB");
  gain_db_ = db;
}

void VirtualCamera::set_region(const drivers::Region& r) {
  drivers::Region full{0, 0, s_.width, s_.height};
  const drivers::Region want = (r.width <= 0 || r.height <= 0) ? full : r;
  if (want.x < 0 || want.y < 0 || want.x + want.width > s_.width || want.y + want.height > s_.height)
    throw drivers::CameraError("the region leaves the sensor");
  region_ = want;
}

double VirtualCamera::expected_counts(double radiance, int colour) const {
  const double gain =
      std::pow(10.0, gain_db_ / 20.0) * (std::pow(2.0, s_.bits) - 1) / s_.full_well;  // counts per electron
  const double filter = colour < 0 ? 1.0 : s_.colour_filters[colour];
  const double electrons =
      filter * radiance * s_.electrons_per_radiance_second * exposure_ + s_.dark_current * exposure_;
  return s_.black_level + gain * electrons;
}

drivers::Frame VirtualCamera::capture(double) {
  const std::vector<float> L = source_(s_.width, s_.height);
  const std::size_t pixels = static_cast<std::size_t>(s_.width) * s_.height;
  if (L.size() != pixels && L.size() != 3 * pixels)
    throw drivers::CameraError("the virtual camera's source gave an image of the wrong size");
  const bool colour_scene = L.size() == 3 * pixels;
  const double counts_per_e = std::pow(10.0, gain_db_ / 20.0) * (std::pow(2.0, s_.bits) - 1) / s_.full_well;
  const double top = std::pow(2.0, s_.bits) - 1;
  drivers::Frame f;
  f.width = region_.width;
  f.height = region_.height;
  f.format = format_;
  f.exposure = exposure_;
  f.gain = gain_db_;
  f.frame_id = ++frames_;
  f.timestamp = static_cast<double>(frames_) * exposure_;
  const int ch = drivers::channels(format_);
  const bool bayer = drivers::is_bayer(format_), eight = drivers::bits_per_value(format_) == 8;
  f.max_value = eight ? 255 : static_cast<int>(top);  // the converter's top in 16-bit frames
  // The filter in front of each value: one per channel (RGB), per site of the 2 x 2 cell (Bayer),
  // or none (grey).
  double filter[2][2][3];
  for (int py = 0; py < 2; ++py)
    for (int px = 0; px < 2; ++px)
      for (int c = 0; c < 3; ++c)
        filter[py][px][c] =
            bayer ? s_.colour_filters[drivers::bayer_colour(format_, px, py)] : (ch == 3 ? s_.colour_filters[c] : 1.0);
  const double per_radiance = s_.electrons_per_radiance_second * exposure_, dark = s_.dark_current * exposure_;
  f.pixels.resize(static_cast<std::size_t>(f.width) * f.height * ch);
  std::uint16_t* out = f.pixels.data();
  // The radiance a value collects: its own channel's in a colour scene (a grey site: the
  // channels' mean, a flat response over the three bands), the one grey value otherwise.
  auto radiance_at = [&](int x, int y, int c) {
    const std::size_t p = static_cast<std::size_t>(y + region_.y) * s_.width + region_.x + x;
    if (!colour_scene) return std::max(0.0f, L[p]);
    const float* rgb = &L[3 * p];
    const int colour = bayer ? drivers::bayer_colour(format_, x & 1, y & 1) : ch == 3 ? c : -1;
    return std::max(0.0f, colour < 0 ? (rgb[0] + rgb[1] + rgb[2]) / 3.0f : rgb[colour]);
  };
  for (int y = 0; y < f.height; ++y) {
    for (int x = 0; x < f.width; ++x) {
      for (int c = 0; c < ch; ++c) {
        // Photo-electrons and dark electrons are Poisson (normal where large), the well fills up.
        double e = filter[y & 1][x & 1][c] * radiance_at(x, y, c) * per_radiance + dark;
        e += std::sqrt(e) * normal(rng_);
        e = std::clamp(e, 0.0, s_.full_well) + s_.read_noise * normal(rng_);
        double v = std::clamp(std::round(s_.black_level + counts_per_e * e), 0.0, top);
        if (eight) v = std::round(v * 255.0 / top);
        *out++ = static_cast<std::uint16_t>(v);
      }
    }
  }
  return f;
}

}  // namespace gonio::sim
