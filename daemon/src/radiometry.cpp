#include "gonio/daemon/radiometry.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <stdexcept>

#include "gonio/daemon/log.h"
#include "gonio/planner/brdf.h"
#include "gonio/planner/scan.h"

namespace gonio::daemon {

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

std::string RadiometryOptions::validate() const {
  if (atlas < 8 || atlas > 2048) return "atlas must lie in [8, 2048] texels per side";
  return views.validate();
}

RadiometryCalibration radiometric_scale(const std::vector<std::vector<gp::Sample>>& views, int channels,
                                        double albedo) {
  if (!(albedo > 0 && albedo <= 1)) throw std::invalid_argument("the reference's albedo must lie in (0, 1]");
  if (channels < 1 || channels > 3) throw std::invalid_argument("a view has 1 or 3 channels");
  const double brdf = albedo / std::numbers::pi;
  RadiometryCalibration out;
  std::vector<std::pair<double, double>> all;
  std::vector<std::vector<std::pair<double, double>>> by_channel(channels);
  for (const auto& samples : views) {
    std::vector<std::pair<double, double>> these;
    for (const gp::Sample& s : samples)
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

RadiometryCalibration calibrate_radiometry(Rig& rig, const ObjectSpec& reference, double albedo,
                                           const RadiometryOptions& o) {
  if (auto why = o.validate(); !why.empty()) throw std::invalid_argument(why);
  if (!(albedo > 0 && albedo <= 1)) throw std::invalid_argument("the reference's albedo must lie in (0, 1]");
  auto log = logger("radiometry");
  LoadedObject loaded = load_object(reference);
  if (!(loaded.radius > 0))
    throw std::invalid_argument("the reference's size is unknown: give radius_mm in [object] for a built-in shape");
  const double R = loaded.radius;
  // Its atlas and visibility, as a scan's reconstruction makes them (the lobe plays no part).
  const gp::PreparedObject object =
      gp::prepare_object(std::move(loaded.mesh), {.resolution = o.atlas}, std::make_shared<gp::LafortuneModel>(),
                         std::vector<double>(gp::kPaperBeta, gp::kPaperBeta + 4));
  const gp::ObjectFrame frame{R, reference.offset};
  if (!rig.gantry().link().connected()) rig.gantry().connect();  // a light on the gantry's bus answers through it
  rig.open_devices();
  if (!(rig.light_intensity() > 0))
    throw std::invalid_argument(
        "the light's intensity is not calibrated (give [light] intensity_w_sr in the rig file)");
  const gp::PinholeCamera intrinsics = calibrated_intrinsics(rig);
  std::vector<std::vector<gp::Sample>> views;
  std::vector<std::string> empty;
  int channels = 0;
  auto skipped = capture_around(rig, o.views, [&](AroundView& v) {
    gp::ViewGeometry g;
    g.camera = frame.camera(intrinsics, v.pose.camera_in_object);
    g.light = frame.point(v.pose.light_in_object);
    g.intensity = rig.light_intensity();
    g.metres_per_unit = R;
    const gp::RadianceImage image = radiance_image(v.capture.image, 1.0);
    channels = image.channels;
    gp::ResampleStats stats;
    std::vector<gp::Sample> samples;
    try {
      samples = gp::resample_view(object.atlas.texels, *object.surface.visibility, g, image, {}, &stats);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(v.name + ": " + e.what());
    }
    if (samples.empty()) {
      empty.push_back(v.name + ": no valid sample (" + std::to_string(stats.seen_and_lit) + " texels seen and lit, " +
                      std::to_string(stats.invalid) + " on invalid pixels)");
      return;
    }
    views.push_back(std::move(samples));
  });
  skipped.insert(skipped.end(), empty.begin(), empty.end());
  if (views.empty())
    throw std::invalid_argument("no view has a sample of the reference" +
                                (skipped.empty() ? "" : ": " + skipped.front()));
  RadiometryCalibration out = radiometric_scale(views, channels, albedo);
  out.skipped = std::move(skipped);
  log->info("radiometry: {:.6g} counts per radiance from {} samples in {} views{}", out.counts_per_radiance,
            out.samples, out.per_view.size(), out.warning.empty() ? "" : "; " + out.warning);
  return out;
}

}  // namespace gonio::daemon
