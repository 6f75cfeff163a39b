// gonio rig: bring-up and manual control of the gantry through the real drivers.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <numbers>
#include <optional>

#include "capture_command.h"
#include "commands.h"

#include "gonio/daemon/scan_spec.h"
#include "gonio/imaging/calibration.h"
#include "gonio/imaging/camera.h"
#include "gonio/light/light.h"
#include "gonio/motion/gantry.h"
#include "gonio/rig/placement_calibration.h"
#include "gonio/rig/radiometry_calibration.h"
#include "gonio/sim/virtual_devices.h"

namespace gonio::cli {

namespace {
namespace gd = gonio::drivers;
constexpr double kDeg = std::numbers::pi / 180.0;

// A direction x,y,z from the command line, scaled to unit length (1e308,0,0 is the x axis).
Eigen::Vector3d direction_arg(const std::string& text, const char* what) {
  const auto v = parse_numbers(text, what);
  if (v.size() != 3) throw std::invalid_argument(std::string(what) + " takes x,y,z");
  return unit_direction(Eigen::Vector3d(v[0], v[1], v[2]), std::string(what) + " " + text);
}

// Prints every axis and the pose; returns the number of axes in fault or e-stopped.
int print_status(gd::Gantry& g) {
  int bad = 0;
  gd::Joints j;
  for (auto* a : g.axes()) {
    gd::AxisReading r;
    std::string note;
    try {
      r = a->read(gd::ModbusAxis::Retry::after_timeout);  // a query: an answer lost once is asked for again
    } catch (const std::exception& e) {
      note = e.what();
    }
    j[a->config().role] = r.position;
    const bool faulty = a->state() == gd::AxisState::fault || a->state() == gd::AxisState::estopped;
    bad += faulty;
    if (note.empty() && !a->fault_message().empty()) note = a->fault_message();
    std::printf("%-14s %-17s %-10s %10.3f deg%s%s%s\n", a->name().c_str(), to_string(a->config().role),
                to_string(a->state()), r.position / kDeg, r.limit_low || r.limit_high ? "  limit switch" : "",
                note.empty() ? "" : "  ", note.c_str());
  }
  const auto pose = g.kinematics().forward(j);
  std::printf("camera at (%.4f %.4f %.4f) m, light at (%.4f %.4f %.4f) m in the object frame\n",
              pose.camera_in_object.x(), pose.camera_in_object.y(), pose.camera_in_object.z(), pose.light_in_object.x(),
              pose.light_in_object.y(), pose.light_in_object.z());
  return bad;
}

}  // namespace

// The object's placement from silhouettes the rig photographs; the spec's own offset and turn
// are the first guess.
int run_placement(rig::Rig& rig, const daemon::ScanSpec& spec, const RigCommand& c) {
  rig::AroundOptions o;
  o.views = c.views;
  const rig::PlacementCalibration r = rig::calibrate_placement(rig, spec.object, o);
  for (const auto& why : r.skipped) std::printf("skipped %s\n", why.c_str());
  const auto& p = r.placement;
  std::printf("%zu views: %.2f %% of the silhouettes' pixels disagree with the mesh's (each view:", r.views.size(),
              100 * p.disagreement);
  for (double d : p.per_view) std::printf(" %.2f", 100 * d);
  std::printf(")\n");
  if (!r.warning.empty()) std::printf("warning: %s\n", r.warning.c_str());
  if (!p.turn_determined)
    std::printf("the silhouettes are the same at any turn (a shape symmetric about the axis): turn_deg kept\n");
  const std::string lines = rig::placement_toml(p);
  std::printf("[object]\n%s", lines.c_str());
  if (!c.out.empty()) {
    std::ofstream out(c.out);
    out << "[object]\n" << lines;
    out.close();
    if (!out) throw std::runtime_error("cannot write '" + c.out + "'");
    std::printf("wrote %s\n", c.out.c_str());
  }
  return 0;
}

// counts_per_radiance from a diffuse reference, written into the camera's calibration.
int run_radiometry(rig::Rig& rig, const daemon::ScanSpec& spec, const RigCommand& c) {
  rig::RadiometryOptions o;
  o.views.views = c.radiometry_views;
  const fit::RadiometryCalibration r = rig::calibrate_radiometry(rig, spec.object, c.albedo, o);
  for (const auto& why : r.skipped) std::printf("skipped %s\n", why.c_str());
  std::printf("%zu views, %zu samples: counts_per_radiance %.6g (each view:", r.per_view.size(), r.samples,
              r.counts_per_radiance);
  for (double v : r.per_view) std::printf(" %.6g", v);
  std::printf(")\n");
  if (r.per_channel.size() > 1)
    std::printf("per channel: %.6g %.6g %.6g\n", r.per_channel[0], r.per_channel[1], r.per_channel[2]);
  if (!r.warning.empty()) std::printf("warning: %s\n", r.warning.c_str());
  gd::CameraCalibration calibration = *rig.calibration();  // calibrate_radiometry needed one
  calibration.counts_per_radiance = r.counts_per_radiance;
  calibration.channel_balance = r.channel_balance();
  base::write_json_file(c.out, rig::calibration_to_json(calibration));
  std::printf("wrote %s\n", c.out.c_str());
  return 0;
}

// The camera's intrinsics from chessboard or ChArUco photographs, written for [camera] calibration. Needs
// no connection to the rig.
int run_calibrate(const RigCommand& c) {
  gd::ChessboardOptions o;
  o.charuco = c.marker_mm > 0;
  o.marker = c.marker_mm / 1000.0;
  o.dictionary = c.dictionary;
  const auto x = c.board.find('x');
  if (x == std::string::npos)
    throw std::invalid_argument(std::string("--board takes COLUMNSxROWS ") + (o.charuco ? "squares" : "inner corners") +
                                ", e.g. 9x6, not '" + c.board + "'");
  o.columns = static_cast<int>(parse_number(c.board.substr(0, x), "--board columns"));
  o.rows = static_cast<int>(parse_number(c.board.substr(x + 1), "--board rows"));
  o.square = c.square_mm / 1000.0;
  o.fix_aspect_ratio = c.fix_aspect;
  const gd::IntrinsicsResult r = gd::calibrate_intrinsics(c.images, o);
  for (const auto& why : r.rejected) std::printf("skipped %s\n", why.c_str());
  std::printf(
      "%d images: fx %.2f fy %.2f cx %.2f cy %.2f (pixel centres at +0.5), k1 %.4f k2 %.4f p1 %.5f p2 %.5f k3 %.4f\n",
      r.used, r.camera.fx, r.camera.fy, r.camera.cx, r.camera.cy, r.camera.distortion[0], r.camera.distortion[1],
      r.camera.distortion[2], r.camera.distortion[3], r.camera.distortion[4]);
  std::printf("reprojection error: RMS %.4f px\n", r.rms);
  base::write_json_file(c.out, rig::calibration_to_json(r.camera));
  std::printf("wrote %s (counts_per_radiance 0: gonio rig radiometry measures it)\n", c.out.c_str());
  return 0;
}

int run_rig(const RigCommand& c) {
  if (c.action == "calibrate") return run_calibrate(c);
  // The numbers given are refused, if they must be, before anything reaches the rig.
  Eigen::Vector3d camera_direction, light_direction;
  double jog_degrees = 0.0;
  if (c.action == "move") {
    camera_direction = direction_arg(c.camera, "--camera");
    light_direction = direction_arg(c.light, "--light");
  } else if (c.action == "jog") {
    jog_degrees = parse_number(c.delta, "jog " + c.axis + " DELTA (degrees)");
  }
  std::optional<daemon::ScanSpec> spec;
  if (c.action == "placement" || c.action == "radiometry") spec = daemon::ScanSpec::load(c.scan);
  // `response` makes the curve the rig file names; every other action needs it there.
  gd::RigConfig config = gd::RigConfig::load(
      c.config, c.action == "response" ? gd::RigConfig::Files::may_be_made : gd::RigConfig::Files::must_exist);
  if (c.port > 0) config.connection.port = c.port;
  // The virtual camera and light, for a rig file that names them (gonio-sim's, served apart).
  auto devices = std::make_shared<rig::DeviceRegistry>();
  sim::add_virtual_devices(*devices, sim::SimConfig::load(c.config));
  rig::Rig rig(std::move(config), std::move(devices));
  gd::Gantry& g = rig.gantry();
  try {
    g.connect();
    if (c.action == "status") {
    } else if (c.action == "home") {
      g.home();
    } else if (c.action == "move") {
      const auto& k = g.kinematics();
      g.move_to_view(k.camera_along(camera_direction), k.light_along(light_direction));
    } else if (c.action == "jog") {
      gd::ModbusAxis* axis = nullptr;
      for (auto* a : g.axes())
        if (a->name() == c.axis) axis = a;
      if (!axis) throw std::invalid_argument("the rig has no axis '" + c.axis + "'");
      gd::Joints j = g.position();
      j[axis->config().role] += jog_degrees * kDeg;
      g.move_to(j);
    } else if (c.action == "capture") {
      return run_capture(rig, {c.out, c.hdr, c.dark, c.exposure_ms / 1000.0});
    } else if (c.action == "response") {
      return run_response(rig, c.out, c.exposure_ms / 1000.0);
    } else if (c.action == "placement") {
      return run_placement(rig, *spec, c);
    } else if (c.action == "radiometry") {
      return run_radiometry(rig, *spec, c);
    } else if (c.action == "estop") {
      g.estop();
    } else if (c.action == "clear") {
      g.clear();
    } else {
      throw std::invalid_argument("unknown rig action '" + c.action +
                                  "' (status, home, move, jog, capture, response, estop, clear)");
    }
  } catch (const gd::DeviceError& e) {
    std::cerr << "gonio: fault: " << e.device() << ": " << e.what() << "\n";
    if (e.kind() == gd::DeviceKind::motion) print_status(g);
    return 1;
  } catch (const base::ConfigError& e) {
    std::cerr << "gonio: error: " << e.what() << "\n";
    return 1;
  }
  return print_status(g) == 0 || c.action == "estop" ? 0 : 1;
}

}  // namespace gonio::cli
