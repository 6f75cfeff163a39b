#include "gonio/rig/rig_views.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "gonio/base/log.h"
#include "gonio/imaging/colour.h"

namespace gonio::rig {

namespace gd = gonio::drivers;

std::string AroundOptions::validate() const {
  if (views < 1 || views > 360) return "views must lie in [1, 360]";
  if (elevations.empty()) return "at least one elevation is needed";
  for (double e : elevations)
    if (!(std::abs(e) < std::numbers::pi / 2)) return "each elevation must lie in (-90, 90) degrees";
  if (!(light_apart >= 0.0 && light_apart < std::numbers::pi / 2))
    return "the light's angle from the camera must lie in [0, 90) degrees";
  return hdr.validate();
}

double azimuth_apart(double separation, double elevation) {
  // Two directions at elevation e, azimuths d apart, are 2 asin(cos e sin(d / 2)) apart.
  const double s = std::sin(0.5 * separation) / std::cos(elevation);
  return s <= 1.0 ? 2.0 * std::asin(s) : std::numeric_limits<double>::quiet_NaN();
}

geometry::PinholeCamera pinhole(const gd::CameraCalibration& calibration) {
  geometry::PinholeCamera c;
  c.width = calibration.width;
  c.height = calibration.height;
  c.fx = calibration.fx;
  c.fy = calibration.fy;
  c.cx = calibration.cx;
  c.cy = calibration.cy;
  c.distortion = calibration.distortion;
  return c;
}

geometry::PinholeCamera calibrated_intrinsics(Rig& rig) {
  const auto calibration = rig.calibration();
  if (!calibration)
    throw std::invalid_argument("the camera is not calibrated (give [camera] calibration in the rig file)");
  return pinhole(*calibration);
}

std::vector<std::string> capture_around(Rig& rig, const AroundOptions& o,
                                        const std::function<void(AroundView&)>& take) {
  if (auto why = o.validate(); !why.empty()) throw std::invalid_argument(why);
  auto log = base::logger("rig");
  gd::Gantry& gantry = rig.gantry();
  if (!gantry.link().connected()) gantry.connect();
  rig.open_devices();
  const geometry::PinholeCamera intrinsics = calibrated_intrinsics(rig);
  const gd::RigConfig& rc = rig.config();
  const auto& tilt = rc.axis(gd::AxisRole::camera_elevation);
  HdrSettings hdr = o.hdr;
  if (!(hdr.exposure > 0)) hdr.exposure = rc.camera.exposure;
  if (!rc.camera.response.empty()) hdr.response = load_response(rc.camera.response, rc.camera.format);
  auto along = [](double a, double e) {
    return Eigen::Vector3d(std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e));
  };

  std::vector<std::string> skipped;
  for (int k = 0; k < o.views; ++k) {
    AroundView v;
    v.name = "view " + std::to_string(k + 1);
    const double azimuth = 2.0 * std::numbers::pi * k / o.views;
    const double elevation = std::clamp(o.elevations[k % o.elevations.size()], tilt.soft_min, tilt.soft_max);
    const double apart = azimuth_apart(rc.min_separation + o.light_apart, elevation);
    if (!std::isfinite(apart)) {
      skipped.push_back(v.name + ": no light at its elevation is far enough from the camera");
      continue;
    }
    const Eigen::Vector3d camera = gantry.kinematics().camera_along(along(azimuth, elevation));
    const Eigen::Vector3d light = gantry.kinematics().light_along(along(azimuth + apart, elevation));
    // A view the rig may not take is skipped; a fault while moving ends it all.
    const auto joints = gantry.kinematics().inverse(camera, light, gantry.position());
    const std::string why = std::holds_alternative<std::string>(joints)
                                ? "unreachable: " + std::get<std::string>(joints)
                                : gantry.why_unsafe(std::get<gd::Joints>(joints));
    if (!why.empty()) {
      skipped.push_back(v.name + ": " + why);
      log->warn("{} not taken: {}", v.name, why);
      continue;
    }
    gantry.move_to(std::get<gd::Joints>(joints));
    v.pose = gantry.kinematics().forward(gantry.position());
    v.camera = intrinsics.placed_at(v.pose.camera_in_object);
    v.capture = capture_hdr(rig, hdr);
    if (v.capture.image.width != intrinsics.width || v.capture.image.height != intrinsics.height)
      throw std::invalid_argument(v.name + ": the frame is " + std::to_string(v.capture.image.width) + " x " +
                                  std::to_string(v.capture.image.height) + ", the calibration's " +
                                  std::to_string(intrinsics.width) + " x " + std::to_string(intrinsics.height));
    take(v);
  }
  return skipped;
}

fit::RadianceImage radiance_image(const gd::HdrImage& image, double counts_per_radiance) {
  if (!(counts_per_radiance > 0)) throw std::invalid_argument("counts_per_radiance must be positive");
  const std::size_t n = static_cast<std::size_t>(image.width) * image.height;
  const bool bayer = gd::is_bayer(image.format);
  const int sites = bayer ? 1 : gd::channels(image.format);
  if (image.radiance.size() != n * sites || image.flags.size() != n * sites)
    throw std::invalid_argument("the HDR image's planes do not match its size");
  std::vector<float> valid01(image.flags.size());
  for (std::size_t i = 0; i < valid01.size(); ++i) valid01[i] = (image.flags[i] & gd::kHdrValid) ? 1.0f : 0.0f;
  std::vector<float> values = image.radiance, valid = valid01;
  if (bayer) {
    values = gd::demosaic(image.radiance, image.width, image.height, image.format);
    valid = gd::demosaic(valid01, image.width, image.height, image.format);
  }
  fit::RadianceImage out;
  out.width = image.width;
  out.height = image.height;
  out.channels = bayer ? 3 : sites;
  out.values.resize(n * out.channels);
  out.valid.assign(n, 1);
  for (std::size_t i = 0; i < n; ++i)
    for (int c = 0; c < out.channels; ++c) {
      const float v = values[i * out.channels + c];
      if (valid[i * out.channels + c] != 1.0f || !std::isfinite(v))
        out.valid[i] = 0;  // a mean of ones is one only if all are
      out.values[i * out.channels + c] = static_cast<float>(v / counts_per_radiance);
    }
  return out;
}

}  // namespace gonio::rig
