#include "gonio/daemon/placement.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "gonio/daemon/log.h"
#include "gonio/drivers/colour.h"

namespace gonio::daemon {

namespace gd = gonio::drivers;
namespace gp = gonio::planner;

namespace {
constexpr double kDeg = std::numbers::pi / 180.0;
}

double azimuth_apart(double separation, double elevation) {
  // Two directions at elevation e, azimuths d apart, are 2 asin(cos e sin(d / 2)) apart.
  const double s = std::sin(0.5 * separation) / std::cos(elevation);
  return s <= 1.0 ? 2.0 * std::asin(s) : std::numeric_limits<double>::quiet_NaN();
}

std::string PlacementCaptureOptions::validate() const {
  if (views < 3 || views > 360) return "views must lie in [3, 360]";
  if (elevations.empty()) return "at least one elevation is needed";
  for (double e : elevations)
    if (!(std::abs(e) < std::numbers::pi / 2)) return "each elevation must lie in (-90, 90) degrees";
  if (!(light_margin >= 0.0 && light_margin < std::numbers::pi / 2)) return "light_margin must lie in [0, 90) degrees";
  return hdr.validate();
}

gp::MeshAtTurn mesh_at_turn(const ObjectSpec& object) {
  ObjectSpec upright = object;
  upright.turn = 0.0;
  const LoadedObject loaded = load_object(upright);
  if (!(loaded.radius > 0)) throw std::invalid_argument("the object's size is unknown: give radius_mm in [object] for a built-in shape");
  const bool sized = object.radius > 0;
  // Metres per unit of the mesh file: its radius in metres over its radius in its own units.
  const double unit_length = sized ? 0.0 : loaded.radius / [&] {
    gp::Mesh copy = loaded.mesh;
    return gp::normalise_to_unit_sphere(copy);
  }();
  // As load_object and prepare_object place it: turned, centred on its bounding box and scaled
  // to its radius (given, or the mesh's own in its file's units).
  return [mesh = loaded.mesh, sized, radius = object.radius, unit_length](double turn) {
    gp::Mesh m = mesh;
    gp::orient_mesh(m, gp::UpAxis::z, turn);
    const double r = gp::normalise_to_unit_sphere(m);
    const double scale = sized ? radius : r * unit_length;
    for (auto& p : m.positions) p *= scale;
    return m;
  };
}

std::vector<std::uint8_t> silhouette_mask(const gd::HdrImage& image) {
  const std::size_t n = static_cast<std::size_t>(image.width) * image.height;
  const int ch = gd::is_bayer(image.format) ? 1 : gd::channels(image.format);
  if (image.radiance.size() != n * ch || image.flags.size() != n * ch)
    throw std::invalid_argument("the HDR image's planes do not match its size");
  // Brightness per pixel: the channels summed; a Bayer site stands for its pixel.
  std::vector<float> brightness(n, 0.0f);
  std::vector<std::uint8_t> clipped(n, 0);
  for (std::size_t i = 0; i < n; ++i)
    for (int c = 0; c < ch; ++c) {
      brightness[i] += image.radiance[i * ch + c];
      clipped[i] |= (image.flags[i * ch + c] & gd::kHdrSaturated) != 0;
    }
  for (std::size_t i = 0; i < n; ++i)
    if (clipped[i]) brightness[i] = std::numeric_limits<float>::infinity();  // brighter than anything measured
  return gp::silhouette_mask(brightness);
}

PlacementCalibration calibrate_placement(Rig& rig, const ObjectSpec& object, const PlacementCaptureOptions& o) {
  if (auto why = o.validate(); !why.empty()) throw std::invalid_argument(why);
  auto log = logger("placement");
  const gp::MeshAtTurn mesh = mesh_at_turn(object);
  gd::Gantry& gantry = rig.gantry();
  if (!gantry.link().connected()) gantry.connect();
  rig.open_devices();
  const auto calibration = rig.calibration();
  if (!calibration) throw std::invalid_argument("the camera is not calibrated (give [camera] calibration in the rig file)");
  gp::PinholeCamera intrinsics;
  intrinsics.width = calibration->width;
  intrinsics.height = calibration->height;
  intrinsics.fx = calibration->fx;
  intrinsics.fy = calibration->fy;
  intrinsics.cx = calibration->cx;
  intrinsics.cy = calibration->cy;
  intrinsics.distortion = calibration->distortion;

  const gd::RigConfig& rc = rig.config();
  const auto& tilt = rc.axis(gd::AxisRole::camera_elevation);
  HdrSettings hdr = o.hdr;
  if (!(hdr.exposure > 0)) hdr.exposure = rc.camera.exposure;
  if (!rc.camera.response.empty()) hdr.response = load_response(rc.camera.response, rc.camera.format);

  PlacementCalibration out;
  for (int k = 0; k < o.views; ++k) {
    const double azimuth = 2.0 * std::numbers::pi * k / o.views;
    const double elevation = std::clamp(o.elevations[k % o.elevations.size()], tilt.soft_min, tilt.soft_max);
    const double apart = azimuth_apart(rc.min_separation + o.light_margin, elevation);
    const std::string name = "view " + std::to_string(k + 1);
    if (!std::isfinite(apart)) {
      out.skipped.push_back(name + ": no light at its elevation is far enough from the camera");
      continue;
    }
    const double light_azimuth = azimuth + apart;
    auto along = [](double a, double e) { return Eigen::Vector3d(std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e)); };
    const Eigen::Vector3d camera = gantry.kinematics().camera_along(along(azimuth, elevation));
    const Eigen::Vector3d light = gantry.kinematics().light_along(along(light_azimuth, elevation));
    // A view the rig may not take is skipped; a fault while moving ends the calibration.
    const auto joints = gantry.kinematics().inverse(camera, light, gantry.position());
    std::string why = std::holds_alternative<std::string>(joints) ? "unreachable: " + std::get<std::string>(joints)
                                                                  : gantry.why_unsafe(std::get<gd::Joints>(joints));
    if (!why.empty()) {
      out.skipped.push_back(name + ": " + why);
      log->warn("placement: {} not taken: {}", name, why);
      continue;
    }
    gantry.move_to(std::get<gd::Joints>(joints));
    const gd::RigPose pose = gantry.kinematics().forward(gantry.position());
    const HdrCapture capture = capture_hdr(rig, hdr);
    if (capture.image.width != intrinsics.width || capture.image.height != intrinsics.height)
      throw std::invalid_argument(name + ": the frame is " + std::to_string(capture.image.width) + " x " +
                                  std::to_string(capture.image.height) + ", the calibration's " +
                                  std::to_string(intrinsics.width) + " x " + std::to_string(intrinsics.height));
    gp::SilhouetteView v{intrinsics.placed_at(pose.camera_in_object), {}};
    try {
      v.mask = silhouette_mask(capture.image);
    } catch (const std::invalid_argument& e) {
      out.skipped.push_back(name + ": " + e.what());
      log->warn("placement: {} not used: {}", name, e.what());
      continue;
    }
    out.views.push_back(std::move(v));
  }
  if (out.views.size() < 3)
    throw std::invalid_argument("only " + std::to_string(out.views.size()) + " views could be taken (3 are needed)" +
                                (out.skipped.empty() ? "" : ": " + out.skipped.front()));
  gp::PlacementOptions po;
  po.offset = object.offset;
  po.turn = object.turn;
  out.placement = gp::estimate_placement(mesh, out.views, po);
  if (out.placement.disagreement > kPlacementDisagreementWarning) {
    char text[200];
    std::snprintf(text, sizeof text, "%.1f %% of the silhouettes' pixels disagree with the mesh's at its best placement: check the mesh, its size (radius_mm, units) and up axis",
                  100 * out.placement.disagreement);
    out.warning = text;
    log->warn("placement: {}", out.warning);
  }
  log->info("placement: offset ({:.2f}, {:.2f}, {:.2f}) mm, turn {:.2f} deg{}, {:.2f} % of the silhouettes disagree ({} views, {} evaluations)",
            out.placement.offset.x() * 1e3, out.placement.offset.y() * 1e3, out.placement.offset.z() * 1e3,
            out.placement.turn / kDeg, out.placement.turn_determined ? "" : " (kept: the shape is symmetric about the axis)",
            100.0 * out.placement.disagreement, out.views.size(), out.placement.evaluations);
  return out;
}

std::string placement_toml(const gp::Placement& p) {
  char text[160];
  std::snprintf(text, sizeof text, "offset_mm = [%.2f, %.2f, %.2f]\nturn_deg = %.2f\n", p.offset.x() * 1e3, p.offset.y() * 1e3,
                p.offset.z() * 1e3, p.turn / kDeg);
  return text;
}

}  // namespace gonio::daemon
