#pragma once
// A rig built from its configuration: the gantry, and the light and camera opened by driver name
// (device_registry.h), with what a view needs of them — the light switched, a frame, an HDR
// bracket merged to radiance.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "gonio/imaging/hdr.h"
#include "gonio/light/light.h"
#include "gonio/motion/gantry.h"
#include "gonio/rig/device_registry.h"

namespace gonio::rig {

class Rig {
 public:
  // Makes the gantry; connects and opens nothing yet. The devices are opened through `devices`
  // (the real drivers by default; the simulator's InProcessSim::devices() adds its own).
  explicit Rig(drivers::RigConfig config,
               std::shared_ptr<const DeviceRegistry> devices = std::make_shared<const DeviceRegistry>());
  ~Rig();
  Rig(const Rig&) = delete;
  Rig& operator=(const Rig&) = delete;

  const drivers::RigConfig& config() const { return gantry_.rig(); }
  drivers::Gantry& gantry() { return gantry_; }
  // Opens the light, then the camera, if not open: ConfigError for an unknown driver, else the
  // driver's error. The gantry must be connected for devices on its bus.
  void open_devices();
  bool devices_open() const { return camera_ != nullptr; }
  // Closes them, so that the next open_devices() opens them afresh (after a device fault).
  void close_devices();
  drivers::Camera& camera();
  drivers::Light& light();
  // "driver id", for metadata.
  std::string camera_name() const;

  // The camera's calibration: the camera's own (a simulated one), else the file [camera]
  // calibration names; none where neither. Throws std::invalid_argument for a bad file.
  std::optional<drivers::CameraCalibration> calibration();
  // The light's radiant intensity now, W/sr: [light] intensity_w_sr times its dimmer setting;
  // 0 where not calibrated.
  double light_intensity();

  void switch_light(bool on);
  drivers::Frame capture(double exposure, double timeout);

 private:
  drivers::Gantry gantry_;
  std::shared_ptr<const DeviceRegistry> devices_;
  std::unique_ptr<drivers::Light> light_;
  std::unique_ptr<drivers::Camera> camera_;
};

// How a view's HDR radiance is taken: `frames` exposures, factors of `step` apart around
// `exposure`, and as many dark frames with the light off where it can be switched off.
struct HdrSettings {
  double exposure = 0.01;  // seconds, the middle of the bracket
  int frames = 5;
  double step = 4.0;
  bool dark_frames = true;
  // Shorter exposures added, each a step below the last, while some pixel is clipped in every
  // frame (a specular highlight): the bracket's peak is what a sharp lobe's fit needs most.
  int extend = 0;
  double timeout = 5.0;         // per frame, seconds
  std::vector<float> response;  // the camera's response curve (empty: linear)
  std::string validate() const;
};

struct HdrCapture {
  std::vector<double> exposures;               // in the order taken: the bracket, then any extension
  std::vector<drivers::Frame> bracket, darks;  // darks empty where the light cannot go dark
  drivers::HdrImage image;
  double valid_fraction = 0.0;
};

// A bracket with the light on, then the darks, then the light on again; merged. Extended
// (settings.extend) while pixels stay saturated, each added exposure with its dark.
HdrCapture capture_hdr(Rig& rig, const HdrSettings& settings);

// The response curve written by save_response, for frames of `format`. Throws
// std::invalid_argument naming the file and what is wrong with it.
std::vector<float> load_response(const std::string& path, drivers::PixelFormat format);
// Recovers the camera's response curve from 7 exposures (x1/8 ... x8 of `exposure`) of the
// scene as it stands, light on, and writes it as JSON.
void save_response(Rig& rig, const std::string& path, double exposure);

// Files of a capture: a frame as PNG (raw values; a mosaic demosaiced to RGB), HDR radiance as
// EXR (Y, or R G B, and "valid": 1 where every value of the pixel is valid).
void write_frame_png(const std::string& path, const drivers::Frame& frame);
void write_radiance_exr(const std::string& path, const drivers::HdrImage& image);

// A calibration file (JSON: width, height, fx, fy, cx, cy, distortion [k1 k2 p1 p2 k3],
// counts_per_radiance), as `gonio rig calibrate` writes it. Throws std::invalid_argument naming
// the file and the key.
drivers::CameraCalibration load_calibration(const std::string& path);
nlohmann::json calibration_to_json(const drivers::CameraCalibration& c);
// Throws std::invalid_argument naming the key where `j` is not a calibration.
drivers::CameraCalibration calibration_from_json(const nlohmann::json& j);

// Joints in the journal and in view metadata: [turntable, camera elevation, light azimuth,
// light elevation] in degrees.
nlohmann::json joints_to_json(const drivers::Joints& joints);
// Throws nlohmann::json::exception where `degrees` is not four numbers.
drivers::Joints joints_from_json(const nlohmann::json& degrees);

}  // namespace gonio::rig
