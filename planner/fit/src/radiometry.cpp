#include "gonio/fit/radiometry.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <stdexcept>

#include "gonio/base/log.h"
#include "gonio/planner/brdf.h"
#include "gonio/planner/plan.h"

namespace gonio::fit {

namespace gp = gonio::planner;

namespace {

// The weighted median of (value, weight) pairs.
double weighted_median(std::vector<std::pair<double, double>> v) {
  std::sort(v.begin(), v.end());
  double total = 0;
  for (const auto& [x, w] : v) total += w;
  double run = 0;
  for (const auto& [x, w] : v) {
    run += w;
    if (run >= 0.5 * total) return x;
  }
  return v.empty() ? 0.0 : v.back().first;
}

}  // namespace

RadiometryCalibration radiometric_scale(const std::vector<std::vector<fit::Sample>>& views, int channels,
                                        double albedo) {
  if (!(albedo > 0 && albedo <= 1)) throw std::invalid_argument("the reference's albedo must lie in (0, 1]");
  if (channels < 1 || channels > 3) throw std::invalid_argument("a view has 1 or 3 channels");
  const double brdf = albedo / std::numbers::pi;
  RadiometryCalibration out;
  std::vector<std::pair<double, double>> all;
  std::vector<std::vector<std::pair<double, double>>> by_channel(channels);
  for (const auto& samples : views) {
    std::vector<std::pair<double, double>> these;
    for (const fit::Sample& s : samples)
      for (int c = 0; c < channels; ++c) {
        const double scale = s.value[c] / brdf;
        if (!std::isfinite(scale) || !(s.weight > 0)) continue;
        these.emplace_back(scale, s.weight);
        by_channel[c].emplace_back(scale, s.weight);
      }
    out.samples += samples.size();
    if (these.empty()) continue;
    out.per_view.push_back(weighted_median(these));
    all.insert(all.end(), these.begin(), these.end());
  }
  if (all.empty()) throw std::invalid_argument("no view has a sample of the reference");
  out.counts_per_radiance = weighted_median(std::move(all));
  for (auto& c : by_channel) out.per_channel.push_back(c.empty() ? 0.0 : weighted_median(std::move(c)));
  const auto [lo, hi] = std::minmax_element(out.per_view.begin(), out.per_view.end());
  if (*hi / *lo - 1 > kRadiometrySpreadWarning) {
    char text[220];
    std::snprintf(
        text, sizeof text,
        "the views disagree by %.1f %% (%.4g to %.4g): is the reference diffuse, and where its [object] says?",
        100 * (*hi / *lo - 1), *lo, *hi);
    out.warning = text;
  }
  return out;
}

}  // namespace gonio::fit
