#pragma once
// The rig's configuration: its axes and how to reach them, its geometry and its limits.
// A TOML file in millimetres and degrees; in code, SI (metres, radians, seconds).

#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "gonio/base/errors.h"
#include "gonio/device/pixel_format.h"
#include "gonio/device/register_profile.h"

namespace gonio::drivers {

// What an axis moves on the common BRDF gantry: a turntable under the object, a camera arm
// that tilts in one vertical plane, a light arm that turns about the vertical and tilts.
enum class AxisRole { turntable, camera_elevation, light_azimuth, light_elevation };
inline constexpr std::pair<AxisRole, std::string_view> kAxisRoleNames[] = {
    {AxisRole::turntable, "turntable"},
    {AxisRole::camera_elevation, "camera_elevation"},
    {AxisRole::light_azimuth, "light_azimuth"},
    {AxisRole::light_elevation, "light_elevation"}};
constexpr const auto& enum_names(AxisRole) {
  return kAxisRoleNames;
}
const char* to_string(AxisRole role);

struct AxisConfig {
  std::string name;
  AxisRole role = AxisRole::turntable;
  int unit = 1;                                   // Modbus unit id
  double counts_per_radian = 0;                   // drive counts per radian of the joint
  double soft_min = 0, soft_max = 0;              // radians
  double max_velocity = 0, max_acceleration = 0;  // rad/s, rad/s^2
  double tolerance = 0;                           // in-position tolerance, radians
  double home_position = 0;                       // the joint's angle after homing, radians
  RegisterProfile profile;
};

struct Connection {
  std::string host = "127.0.0.1";  // Modbus TCP; or, with `device`, Modbus RTU
  int port = 502;
  std::string device;
  int baud = 115200;
  double timeout = 0.2;             // per request, seconds
  double reconnect_backoff = 0.05;  // first retry delay, doubled per attempt, seconds
  int reconnect_attempts = 5;
};

// The camera the rig photographs with: "virtual" (the simulator's: renders its scene), "aravis"
// (by Aravis id) or "v4l2" (a /dev/video node).
struct CameraConfig {
  std::string driver = "virtual";
  std::string id;
  double exposure = 0.01;  // seconds
  double gain = 0.0;       // dB (Aravis), device units (V4L2)
  PixelFormat format = PixelFormat::mono16;
  int width = 640, height = 480;
  // An 8-bit camera that is not linear: its response curve (written by `gonio rig response`),
  // a path relative to the rig file's folder unless absolute. Empty: the camera is linear.
  std::string response;
  // Its calibration (JSON: width, height, fx, fy, cx, cy, distortion, counts_per_radiance), the
  // same way relative; empty: none (a simulated camera knows its own).
  std::string calibration;
};

// The light: "virtual" (gonio-sim's point light at the light arm), "fixed" (always on) or
// "usb" (a lamp controller through libusb).
struct LightConfig {
  std::string driver = "virtual";
  std::uint16_t vendor = 0, product = 0;
  int interface = 0, endpoint = 1;
  std::vector<std::uint8_t> on_command, off_command, intensity_prefix;
  // "modbus": the unit and registers of its relay or dimmer (see ModbusLightConfig).
  int unit = 0, switch_register = 0, intensity_register = 1, intensity_full_scale = 1000;
  // Radiant intensity at full output towards the object, W/sr (0: not calibrated): what turns
  // radiance into BRDF values.
  double intensity_w_sr = 0;
};

struct RigConfig {
  std::string name;
  Connection connection;
  double camera_radius = 0.6, light_radius = 0.6;  // arm lengths from their pivots, metres
  // Heights of the arms' pivots above the object's centre, metres.
  double camera_pivot_height = 0.0, light_pivot_height = 0.0;
  // How far the camera and the lamp sit beside their arms' planes (along the tilt axis), metres.
  double camera_side_offset = 0.0, light_side_offset = 0.0;
  double min_separation = 0.0;  // least angle between camera and light seen from the centre, radians
  std::vector<AxisConfig> axes;
  CameraConfig camera;
  LightConfig light;

  const AxisConfig& axis(AxisRole role) const;
  // Strict: an unknown key, a wrong type, a missing axis or an out-of-range value is an error
  // naming the file, line and key. The [sim] table is the simulator's (sim/sim_config.h): it is
  // left to it, unread here.
  // Files the rig file names (the camera's response curve) must exist, except for the rig
  // procedures that make them (`gonio rig response`).
  enum class Files { must_exist, may_be_made };
  static RigConfig load(const std::filesystem::path& path, Files files = Files::must_exist);
  static RigConfig parse(const std::string& text, const std::string& source_name, Files files = Files::must_exist);
};

}  // namespace gonio::drivers
