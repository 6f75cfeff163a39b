#include "gonio/rig/radiometry_calibration.h"

#include <stdexcept>

#include "gonio/base/log.h"
#include "gonio/planner/brdf.h"
#include "gonio/planner/plan.h"

namespace gonio::rig {

namespace gp = gonio::planner;

std::string RadiometryOptions::validate() const {
  if (atlas < 8 || atlas > 2048) return "atlas must lie in [8, 2048] texels per side";
  return views.validate();
}

fit::RadiometryCalibration calibrate_radiometry(Rig& rig, const geometry::ObjectSpec& reference, double albedo,
                                                const RadiometryOptions& o) {
  if (auto why = o.validate(); !why.empty()) throw std::invalid_argument(why);
  if (!(albedo > 0 && albedo <= 1)) throw std::invalid_argument("the reference's albedo must lie in (0, 1]");
  auto log = base::logger("radiometry");
  geometry::LoadedObject loaded = geometry::load_object(reference);
  if (!(loaded.radius > 0))
    throw std::invalid_argument("the reference's size is unknown: give radius_mm in [object] for a built-in shape");
  const double R = loaded.radius;
  // Its atlas and visibility, as a scan's reconstruction makes them (the lobe plays no part).
  const gp::PreparedObject object =
      gp::prepare_object(std::move(loaded.mesh), {.resolution = o.atlas}, std::make_shared<gp::LafortuneModel>(),
                         std::vector<double>(gp::kPaperBeta, gp::kPaperBeta + 4));
  const geometry::ObjectFrame frame{R, reference.offset};
  if (!rig.gantry().link().connected()) rig.gantry().connect();  // a light on the gantry's bus answers through it
  rig.open_devices();
  if (!(rig.light_intensity() > 0))
    throw std::invalid_argument(
        "the light's intensity is not calibrated (give [light] intensity_w_sr in the rig file)");
  const geometry::PinholeCamera intrinsics = calibrated_intrinsics(rig);
  std::vector<std::vector<fit::Sample>> views;
  std::vector<std::string> empty;
  int channels = 0;
  auto skipped = capture_around(rig, o.views, [&](AroundView& v) {
    fit::ViewGeometry g;
    g.camera = frame.camera(intrinsics, v.pose.camera_in_object);
    g.light = frame.point(v.pose.light_in_object);
    g.intensity = rig.light_intensity();
    g.metres_per_unit = R;
    const fit::RadianceImage image = radiance_image(v.capture.image, 1.0);
    channels = image.channels;
    fit::ResampleStats stats;
    std::vector<fit::Sample> samples;
    try {
      samples = fit::resample_view(object.atlas.texels, *object.surface.visibility, g, image, {}, &stats);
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
  fit::RadiometryCalibration out = fit::radiometric_scale(views, channels, albedo);
  out.skipped = std::move(skipped);
  log->info("radiometry: {:.6g} counts per radiance from {} samples in {} views{}", out.counts_per_radiance,
            out.samples, out.per_view.size(), out.warning.empty() ? "" : "; " + out.warning);
  return out;
}

}  // namespace gonio::rig
