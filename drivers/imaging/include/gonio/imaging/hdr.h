#pragma once
// High dynamic range from an exposure bracket: dark frames subtracted, each pixel's radiance
// (counts per second) estimated from the exposures where it is neither saturated nor lost in the
// noise, with a mask that says which pixels are valid and why not. A linear sensor needs no
// curve; for one that is not, calibrate its response first.

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "gonio/imaging/camera.h"

namespace gonio::drivers {

struct HdrOptions {
  double saturation = 0.95;  // of full scale: at or above this a raw value is clipped
  double floor = 30.0;       // counts above dark: below this a value is noise
  // A pixel whose dark frame reads this fraction of full scale or more is hot: never valid.
  double hot = 0.05;
  // The exposure set puts every radiance of the expected range at least this fraction of
  // saturation in some frame, where shot noise is small.
  double well_exposed = 0.4;
  // A camera whose response is not linear (8-bit, as most such are): the linear value of each raw
  // value, 256 per channel, value-major (from calibrate_response()). Saturation, floor and hot
  // tests stay on raw values; radiance is then in the curve's units per second. Empty: linear.
  std::vector<float> response;
  std::string validate() const;
};

enum HdrFlag : std::uint8_t {
  kHdrValid = 1,
  kHdrSaturated = 2,     // clipped in every exposure
  kHdrUnderExposed = 4,  // below the floor in every exposure
  kHdrHot = 8,
};

struct HdrImage {
  int width = 0, height = 0;
  // The bracket's layout: one value per site (grey or a Bayer mosaic), or RGB interleaved. Each
  // value is merged on its own: raw sites of a linear sensor are linear, so demosaic afterwards.
  PixelFormat format = PixelFormat::mono16;
  std::vector<float> radiance;      // counts per second; 0 where not valid
  std::vector<std::uint8_t> flags;  // HdrFlag bits, one per value
};

// bracket: frames of one scene at different exposures, same size and format. darks: frames
// with the light off (any exposures; each frame takes the dark of nearest exposure), or none.
// Throws CameraError for an empty bracket or frames that do not match.
HdrImage merge_bracket(std::span<const Frame> bracket, std::span<const Frame> darks, const HdrOptions& options);

// The response curve of an 8-bit camera from a bracket of one static scene at several exposures
// (Debevec and Malik's method, through OpenCV): 256 x channels linear values, value-major,
// increasing. Throws CameraError for fewer than two frames, frames that differ, or 16 bits.
std::vector<float> calibrate_response(std::span<const Frame> bracket);

// Exposures (seconds, ascending) for radiances from `darkest` to `brightest` (counts per
// second): the longest puts `darkest` well exposed, the shortest keeps `brightest` under
// saturation, and neighbours overlap. At most `max_count`; within [min_exposure, max_exposure].
// Throws CameraError where the range does not fit in max_count exposures.
std::vector<double> choose_exposures(double darkest, double brightest, int full_scale, const HdrOptions& options,
                                     int max_count, double min_exposure, double max_exposure);

}  // namespace gonio::drivers
