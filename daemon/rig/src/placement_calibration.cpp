#include "gonio/rig/placement_calibration.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "gonio/base/log.h"

namespace gonio::rig {

namespace gd = gonio::drivers;

namespace {
constexpr double kDeg = std::numbers::pi / 180.0;
}

fit::MeshAtTurn mesh_at_turn(const geometry::ObjectSpec& object) {
  geometry::ObjectSpec upright = object;
  upright.turn = 0.0;
  const geometry::LoadedObject loaded = geometry::load_object(upright);
  if (!(loaded.radius > 0))
    throw std::invalid_argument("the object's size is unknown: give radius_mm in [object] for a built-in shape");
  const bool sized = object.radius > 0;
  // Metres per unit of the mesh file: its radius in metres over its radius in its own units.
  const double unit_length = sized ? 0.0 : loaded.radius / [&] {
    geometry::Mesh copy = loaded.mesh;
    return geometry::normalise_to_unit_sphere(copy);
  }();
  // As load_object and prepare_object place it: turned, centred on its bounding box and scaled
  // to its radius (given, or the mesh's own in its file's units).
  return [mesh = loaded.mesh, sized, radius = object.radius, unit_length](double turn) {
    geometry::Mesh m = mesh;
    geometry::orient_mesh(m, geometry::UpAxis::z, turn);
    const double r = geometry::normalise_to_unit_sphere(m);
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
  return fit::silhouette_mask(brightness);
}

PlacementCalibration calibrate_placement(Rig& rig, const geometry::ObjectSpec& object, const AroundOptions& o) {
  if (o.views < 3)
    throw std::invalid_argument("views must be 3 or more: the placement needs silhouettes from three sides");
  auto log = base::logger("placement");
  const fit::MeshAtTurn mesh = mesh_at_turn(object);
  PlacementCalibration out;
  std::vector<std::string> unused;
  out.skipped = capture_around(rig, o, [&](AroundView& v) {
    try {
      out.views.push_back({v.camera, silhouette_mask(v.capture.image)});
    } catch (const std::invalid_argument& e) {
      unused.push_back(v.name + ": " + e.what());
      log->warn("placement: {} not used: {}", v.name, e.what());
    }
  });
  out.skipped.insert(out.skipped.end(), unused.begin(), unused.end());
  if (out.views.size() < 3)
    throw std::invalid_argument("only " + std::to_string(out.views.size()) + " views could be taken (3 are needed)" +
                                (out.skipped.empty() ? "" : ": " + out.skipped.front()));
  fit::PlacementOptions po;
  po.offset = object.offset;
  po.turn = object.turn;
  out.placement = fit::estimate_placement(mesh, out.views, po);
  if (out.placement.disagreement > kPlacementDisagreementWarning) {
    char text[200];
    std::snprintf(text, sizeof text,
                  "%.1f %% of the silhouettes' pixels disagree with the mesh's at its best placement: check the mesh, "
                  "its size (radius_mm, units) and up axis",
                  100 * out.placement.disagreement);
    out.warning = text;
    log->warn("placement: {}", out.warning);
  }
  log->info(
      "placement: offset ({:.2f}, {:.2f}, {:.2f}) mm, turn {:.2f} deg{}, {:.2f} % of the silhouettes disagree ({} "
      "views, {} evaluations)",
      out.placement.offset.x() * 1e3, out.placement.offset.y() * 1e3, out.placement.offset.z() * 1e3,
      out.placement.turn / kDeg, out.placement.turn_determined ? "" : " (kept: the shape is symmetric about the axis)",
      100.0 * out.placement.disagreement, out.views.size(), out.placement.evaluations);
  return out;
}

std::string placement_toml(const fit::Placement& p) {
  char text[160];
  std::snprintf(text, sizeof text, "offset_mm = [%.2f, %.2f, %.2f]\nturn_deg = %.2f\n", p.offset.x() * 1e3,
                p.offset.y() * 1e3, p.offset.z() * 1e3, p.turn / kDeg);
  return text;
}

}  // namespace gonio::rig
