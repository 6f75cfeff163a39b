#pragma once
// The virtual camera: a radiance image (what the renderer gives for the rig's current pose and
// light) turned into raw sensor values the way a machine-vision sensor does it — exposure,
// gain, shot noise, dark current, read noise, a 12-bit converter, saturation — seeded, so a
// scan in simulation is reproducible. Behind the same Camera interface as the real drivers.

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <random>
#include <vector>

#include "gonio/imaging/camera.h"

namespace gonio::sim {

struct SensorModel {
  int width = 1024, height = 1024;
  double electrons_per_radiance_second = 2e4;  // photo-electrons per (W m^-2 sr^-1) per second
  double full_well = 20000;                    // electrons
  double read_noise = 3.0;                     // electrons rms
  double dark_current = 5.0;                   // electrons per second
  int bits = 12;                               // converter resolution: full well maps to 2^bits - 1 at gain 0 dB
  double black_level = 64;                     // counts added to every value (before clipping)
  // Colour frames: the red, green and blue filters' share of the light a bare site collects
  // (a grey scene's colours differ by these alone).
  std::array<double, 3> colour_filters{0.45, 1.0, 0.7};
  std::uint64_t seed = 1;
};

// Radiance (W m^-2 sr^-1) per pixel of a width x height image, row 0 at the top: one value a
// pixel (grey), or three (red, green, blue, interleaved).
using RadianceSource = std::function<std::vector<float>(int width, int height)>;

class VirtualCamera final : public drivers::Camera {
 public:
  VirtualCamera(SensorModel sensor, RadianceSource source);

  std::string id() const override { return "virtual"; }
  void set_exposure(double seconds) override;
  void set_gain(double decibels) override;
  void set_format(drivers::PixelFormat format) override { format_ = format; }
  void set_region(const drivers::Region& region) override;
  drivers::Frame capture(double timeout) override;
  void reconnect() override {}

  // The noiseless mean a value of this radiance reads at the current settings (counts,
  // unclipped): a grey site, or (colour 0-2) one behind the red, green or blue filter.
  double expected_counts(double radiance, int colour = -1) const;
  const SensorModel& sensor() const { return s_; }

 private:
  SensorModel s_;
  RadianceSource source_;
  std::mt19937_64 rng_;
  double exposure_ = 0.01, gain_db_ = 0.0;
  drivers::PixelFormat format_ = drivers::PixelFormat::mono16;
  drivers::Region region_;
  std::uint64_t frames_ = 0;
};

}  // namespace gonio::sim
