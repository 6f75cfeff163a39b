#pragma once
// The camera's radiometric scale (`counts_per_radiance` of its calibration), measured on the rig
// (`gonio rig radiometry`, rig/radiometry_calibration.h): a diffuse reference of known albedo (a white or grey
// standard) stands on the turntable where the scan's [object] says; the gantry photographs it from views around it;
// each view is resampled into the reference's atlas at a scale of 1, and since a diffuse surface's BRDF is albedo / pi
// everywhere, every sample says counts per radiance:
//   value (counts per second per irradiance) = counts_per_radiance * albedo / pi.

#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "gonio/fit/resample.h"

namespace gonio::fit {

struct RadiometryCalibration {
  double counts_per_radiance = 0.0;  // the weighted median over every sample and channel
  std::vector<double> per_view;      // each view's own
  std::vector<double> per_channel;   // each channel's own (a colour camera's white balance)
  // Each channel's own over counts_per_radiance: the calibration's channel_balance (1 in mono,
  // and for a channel without a scale of its own).
  std::array<double, 3> channel_balance() const {
    std::array<double, 3> b{1.0, 1.0, 1.0};
    if (per_channel.size() != 3 || !(counts_per_radiance > 0)) return b;
    for (std::size_t c = 0; c < 3; ++c)
      if (per_channel[c] > 0 && std::isfinite(per_channel[c])) b[c] = per_channel[c] / counts_per_radiance;
    return b;
  }
  std::size_t samples = 0;
  std::vector<std::string> skipped;  // views not taken or without samples, each saying why
  // Not empty where the views disagree by more than kRadiometrySpreadWarning (a reference that
  // is not diffuse, or not where the spec puts it).
  std::string warning;
};

inline constexpr double kRadiometrySpreadWarning = 0.03;

// The scale from the samples of views already resampled at a scale of 1 (value per channel,
// counts per second per W m^-2), each view's samples apart. Throws std::invalid_argument where
// there are none or the albedo is not in (0, 1].
RadiometryCalibration radiometric_scale(const std::vector<std::vector<fit::Sample>>& views, int channels,
                                        double albedo);

}  // namespace gonio::fit
