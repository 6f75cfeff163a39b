// gonio rig capture: one frame (or an HDR bracket) with the configured camera and light, at
// the gantry's present pose, written with its metadata.
#include "capture_command.h"

#include <fstream>
#include <iostream>
#include <numbers>

#include <nlohmann/json.hpp>

#include "gonio/daemon/planning_session.h"

namespace gonio::cli {

namespace gd = gonio::drivers;

int run_capture(rig::Rig& rig, const CaptureOptions& c) {
  const std::string ext = c.out.size() > 4 ? c.out.substr(c.out.size() - 4) : "";
  if (c.hdr ? ext != ".exr" : ext != ".png")
    throw std::invalid_argument(c.hdr ? "--hdr writes radiance: --out must name a .exr file"
                                      : "--out must name a .png file (or use --hdr with .exr)");
  const gd::RigConfig& config = rig.config();
  const gd::Joints joints = rig.gantry().position();
  const gd::RigPose pose = rig.gantry().kinematics().forward(joints);
  rig.open_devices();
  const double exposure = c.exposure > 0 ? c.exposure : config.camera.exposure;
  constexpr double kDeg = std::numbers::pi / 180.0;
  nlohmann::json meta = {{"camera", rig.camera_name()},
                         {"light", config.light.driver},
                         {"camera_in_object_m", daemon::to_json(pose.camera_in_object)},
                         {"light_in_object_m", daemon::to_json(pose.light_in_object)},
                         {"joints_deg",
                          {joints.turntable / kDeg, joints.camera_elevation / kDeg, joints.light_azimuth / kDeg,
                           joints.light_elevation / kDeg}}};
  if (!c.hdr) {
    rig.switch_light(!c.dark);
    const gd::Frame f = rig.capture(exposure, 5.0);
    double mean = 0;
    for (auto v : f.pixels) mean += v;
    mean /= double(std::max<std::size_t>(1, f.pixels.size()));
    rig::write_frame_png(c.out, f);  // a mosaic demosaiced; the raw layout goes into the metadata
    meta.update({{"width", f.width},
                 {"height", f.height},
                 {"format", gd::to_string(f.format)},
                 {"demosaiced", gd::is_bayer(f.format)},
                 {"exposure_s", f.exposure},
                 {"gain", f.gain},
                 {"frame_id", f.frame_id},
                 {"timestamp_s", f.timestamp},
                 {"light_on", !c.dark},
                 {"mean_value", mean}});
  } else {
    rig::HdrSettings hdr;
    hdr.exposure = exposure;
    if (!config.camera.response.empty()) {
      hdr.response = rig::load_response(config.camera.response, config.camera.format);
      meta["response"] = config.camera.response;
    }
    const rig::HdrCapture capture = rig::capture_hdr(rig, hdr);
    rig::write_radiance_exr(c.out, capture.image);
    meta.update({{"width", capture.image.width},
                 {"height", capture.image.height},
                 {"exposures_s", capture.exposures},
                 {"dark_frames", !capture.darks.empty()},
                 {"format", gd::to_string(capture.image.format)},
                 {"demosaiced", gd::is_bayer(capture.image.format)},
                 {"valid_fraction", capture.valid_fraction},
                 {"radiance_unit", "counts per second"}});
  }
  const std::string json_path = c.out.substr(0, c.out.size() - 4) + ".json";
  std::ofstream(json_path) << meta.dump(2) << "\n";
  std::cout << "wrote " << c.out << " and " << json_path << "\n";
  return 0;
}

int run_response(rig::Rig& rig, const std::string& out, double exposure) {
  if (out.size() < 5 || out.substr(out.size() - 5) != ".json")
    throw std::invalid_argument("--out must name a .json file");
  rig::save_response(rig, out, exposure > 0 ? exposure : rig.config().camera.exposure);
  std::cout << "wrote " << out << "\n";
  return 0;
}

}  // namespace gonio::cli
