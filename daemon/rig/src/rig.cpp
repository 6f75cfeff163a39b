#include "gonio/rig/rig.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <numbers>

#include <nlohmann/json.hpp>

#include "gonio/base/input.h"
#include "gonio/base/log.h"
#include "gonio/fit/image_files.h"
#include "gonio/imaging/colour.h"
#include "gonio/rig/device_registry.h"
#include "gonio/rig/rig_views.h"

namespace gonio::rig {

namespace gd = gonio::drivers;

Rig::Rig(gd::RigConfig config, std::shared_ptr<const DeviceRegistry> devices)
    : gantry_(std::move(config)), devices_(std::move(devices)) {}
Rig::~Rig() = default;

void Rig::open_devices() {
  if (!light_) light_ = devices_->open_light({config(), gantry_, nullptr});
  if (!camera_) camera_ = devices_->open_camera({config(), gantry_, light_.get()});
}

void Rig::close_devices() {
  camera_.reset();
  light_.reset();
}

gd::Camera& Rig::camera() {
  open_devices();
  return *camera_;
}

gd::Light& Rig::light() {
  open_devices();
  return *light_;
}

std::optional<gd::CameraCalibration> Rig::calibration() {
  if (auto own = camera().calibration()) return own;
  if (config().camera.calibration.empty()) return std::nullopt;
  return load_calibration(config().camera.calibration);
}

double Rig::light_intensity() {
  return config().light.intensity_w_sr * light().intensity();
}

nlohmann::json calibration_to_json(const gd::CameraCalibration& c) {
  return {{"width", c.width},
          {"height", c.height},
          {"fx", c.fx},
          {"fy", c.fy},
          {"cx", c.cx},
          {"cy", c.cy},
          {"distortion", c.distortion},
          {"counts_per_radiance", c.counts_per_radiance},
          {"channel_balance", c.channel_balance}};
}

gd::CameraCalibration calibration_from_json(const nlohmann::json& j) {
  if (!j.is_object()) throw std::invalid_argument("a calibration is a JSON object");
  gd::CameraCalibration c;
  auto number = [&](const char* key, double lo) {
    const auto it = j.find(key);
    if (it == j.end() || !it->is_number()) throw std::invalid_argument(std::string(key) + ": missing or not a number");
    const double v = it->get<double>();
    if (!std::isfinite(v) || v < lo)
      throw std::invalid_argument(std::string(key) + ": must be a finite number >= " + std::to_string(lo));
    return v;
  };
  c.width = static_cast<int>(number("width", 1));
  c.height = static_cast<int>(number("height", 1));
  c.fx = number("fx", 1e-6);
  c.fy = number("fy", 1e-6);
  c.cx = number("cx", -1e9);
  c.cy = number("cy", -1e9);
  c.counts_per_radiance = number("counts_per_radiance", 0);
  if (const auto it = j.find("channel_balance"); it != j.end()) {
    if (!it->is_array() || it->size() != 3)
      throw std::invalid_argument("channel_balance: takes three numbers, red green blue");
    for (std::size_t k = 0; k < 3; ++k) {
      if (!(*it)[k].is_number() || !((*it)[k].get<double>() > 0) || !std::isfinite((*it)[k].get<double>()))
        throw std::invalid_argument("channel_balance: takes three finite numbers > 0");
      c.channel_balance[k] = (*it)[k].get<double>();
    }
  }
  if (const auto it = j.find("distortion"); it != j.end()) {
    if (!it->is_array() || it->size() != 5)
      throw std::invalid_argument("distortion: takes five numbers, k1 k2 p1 p2 k3");
    for (int k = 0; k < 5; ++k) {
      if (!(*it)[k].is_number() || !std::isfinite((*it)[k].get<double>()))
        throw std::invalid_argument("distortion: takes five finite numbers");
      c.distortion[k] = (*it)[k].get<double>();
    }
  }
  return c;
}

gd::CameraCalibration load_calibration(const std::string& path) {
  const nlohmann::json j = base::read_json_file(path, [](const base::JsonPath& at) {
    std::string key;
    for (const auto& k : at) key += (key.empty() ? "" : ".") + k;
    return "key " + key;
  });
  try {
    return calibration_from_json(j);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument("camera calibration " + path + ": " + e.what());
  }
}

std::string Rig::camera_name() const {
  const auto& c = config().camera;
  return c.driver + (c.id.empty() ? "" : " " + c.id);
}

void Rig::switch_light(bool on) {
  if (on) {
    light().on();
  } else {
    light().off();
  }
}

gd::Frame Rig::capture(double exposure, double timeout) {
  camera().set_exposure(exposure);
  return camera().capture(timeout);
}

std::string HdrSettings::validate() const {
  if (!(exposure > 0) || !std::isfinite(exposure)) return "the exposure must be a positive number of seconds";
  if (frames < 1 || frames > 15) return "an HDR bracket takes 1 to 15 frames";
  if (!(step > 1 && step <= 16)) return "the bracket's step must lie in (1, 16]";
  if (extend < 0 || frames + extend > 15) return "an HDR bracket, extension included, takes at most 15 frames";
  if (!(timeout > 0)) return "the frame timeout must be positive";
  return {};
}

HdrCapture capture_hdr(Rig& rig, const HdrSettings& s) {
  if (auto why = s.validate(); !why.empty()) throw std::invalid_argument(why);
  HdrCapture c;
  for (int k = 0; k < s.frames; ++k) c.exposures.push_back(s.exposure * std::pow(s.step, k - (s.frames - 1) / 2.0));
  const bool darks = s.dark_frames && rig.light().switchable();
  rig.switch_light(true);
  for (double e : c.exposures) c.bracket.push_back(rig.capture(e, s.timeout));
  if (darks) {
    rig.switch_light(false);
    for (double e : c.exposures) c.darks.push_back(rig.capture(e, s.timeout));
    rig.switch_light(true);
  }
  gd::HdrOptions options;
  options.response = s.response;
  c.image = gd::merge_bracket(c.bracket, c.darks, options);
  auto saturated = [&] {
    return std::any_of(c.image.flags.begin(), c.image.flags.end(),
                       [](std::uint8_t f) { return (f & gd::kHdrSaturated) != 0; });
  };
  for (int k = 0; k < s.extend && saturated(); ++k) {
    const double shortest = *std::min_element(c.exposures.begin(), c.exposures.end());
    gd::Frame lit = rig.capture(shortest / s.step, s.timeout);
    // A camera at its shortest exposure rounds up: a frame no shorter than the last adds nothing.
    const double taken = lit.exposure > 0 ? lit.exposure : shortest / s.step;
    if (!(taken < shortest * (1 - 1e-6))) {
      base::logger("rig")->info("the bracket stops at {} s: the camera takes no shorter exposure", shortest);
      break;
    }
    c.exposures.push_back(taken);
    c.bracket.push_back(std::move(lit));
    if (darks) {
      rig.switch_light(false);
      c.darks.push_back(rig.capture(taken, s.timeout));
      rig.switch_light(true);
    }
    c.image = gd::merge_bracket(c.bracket, c.darks, options);
  }
  std::size_t good = 0;
  for (auto f : c.image.flags) good += (f & gd::kHdrValid) != 0;
  c.valid_fraction = double(good) / double(std::max<std::size_t>(1, c.image.flags.size()));
  return c;
}

std::vector<float> load_response(const std::string& path, gd::PixelFormat format) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument("cannot read the response curve '" + path + "'");
  nlohmann::json j;
  try {
    in >> j;
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument("the response curve '" + path + "' is not JSON: " + e.what());
  }
  if (!j.contains("format") || !j["format"].is_string() || !j.contains("response") || !j["response"].is_array())
    throw std::invalid_argument("the response curve '" + path + "' has no format and response");
  const std::string made_for = j["format"].get<std::string>();
  if (made_for != gd::to_string(format))
    throw std::invalid_argument("the response curve '" + path + "' is for " + made_for + " frames; the camera gives " +
                                gd::to_string(format));
  std::vector<float> curve;
  for (const auto& v : j["response"]) {
    if (!v.is_number())
      throw std::invalid_argument("the response curve '" + path + "' holds a value that is not a number");
    curve.push_back(v.get<float>());
  }
  if (curve.size() != 256u * gd::channels(format))
    throw std::invalid_argument("the response curve '" + path + "' has " + std::to_string(curve.size()) +
                                " values, not " + std::to_string(256 * gd::channels(format)));
  return curve;
}

void save_response(Rig& rig, const std::string& path, double exposure) {
  rig.switch_light(true);
  std::vector<gd::Frame> bracket;
  std::vector<double> exposures;
  for (int k = -3; k <= 3; ++k) {
    exposures.push_back(exposure * std::pow(2.0, k));
    bracket.push_back(rig.capture(exposures.back(), 5.0));
  }
  const std::vector<float> curve = gd::calibrate_response(bracket);
  const nlohmann::json j = {{"camera", rig.camera_name()},
                            {"format", gd::to_string(bracket.front().format)},
                            {"channels", gd::channels(bracket.front().format)},
                            {"exposures_s", exposures},
                            {"response", curve}};
  std::ofstream file(path);
  file << j.dump(1) << "\n";
  if (!file) throw std::runtime_error("cannot write '" + path + "'");
}

void write_frame_png(const std::string& path, const gd::Frame& f) {
  const gd::Frame image = gd::is_bayer(f.format) ? gd::to_rgb(f) : f;
  const int ch = gd::channels(image.format);
  if (gd::bits_per_value(image.format) == 16) {
    fit::write_png(path, image.width, image.height, ch, 16, image.pixels.data());
  } else {
    std::vector<std::uint8_t> p(image.pixels.begin(), image.pixels.end());
    fit::write_png(path, image.width, image.height, ch, 8, p.data());
  }
}

void write_radiance_exr(const std::string& path, const gd::HdrImage& img) {
  const std::size_t n = static_cast<std::size_t>(img.width) * img.height;
  const fit::RadianceImage r = radiance_image(img, 1.0);  // counts per second, as merged
  const int ch = r.channels;
  std::vector<std::string> names = ch == 3 ? std::vector<std::string>{"R", "G", "B"} : std::vector<std::string>{"Y"};
  names.push_back("valid");
  std::vector<std::vector<float>> planes(ch + 1, std::vector<float>(n));
  for (std::size_t i = 0; i < n; ++i) {
    for (int c = 0; c < ch; ++c) planes[c][i] = r.values[i * ch + c];
    planes[ch][i] = r.valid[i] ? 1.0f : 0.0f;
  }
  std::vector<std::pair<std::string, const float*>> channels;
  for (std::size_t k = 0; k < names.size(); ++k) channels.emplace_back(names[k], planes[k].data());
  fit::write_exr(path, img.width, img.height, channels);
}

nlohmann::json joints_to_json(const gd::Joints& j) {
  constexpr double kDeg = std::numbers::pi / 180.0;
  return {j.turntable / kDeg, j.camera_elevation / kDeg, j.light_azimuth / kDeg, j.light_elevation / kDeg};
}

gd::Joints joints_from_json(const nlohmann::json& degrees) {
  constexpr double kDeg = std::numbers::pi / 180.0;
  if (!degrees.is_array() || degrees.size() != 4)
    throw nlohmann::json::other_error::create(501, "joints take 4 numbers", &degrees);
  gd::Joints j;
  j.turntable = degrees.at(0).get<double>() * kDeg;
  j.camera_elevation = degrees.at(1).get<double>() * kDeg;
  j.light_azimuth = degrees.at(2).get<double>() * kDeg;
  j.light_elevation = degrees.at(3).get<double>() * kDeg;
  return j;
}

}  // namespace gonio::rig
