#pragma once
// Cameras: what the rig photographs with. A camera is opened by its configured id; it takes
// exposure, gain, pixel format and region, and captures one frame per software trigger.
// Disconnects and timeouts are CameraError: the caller may reconnect() and go on.

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "gonio/device/device_error.h"
#include "gonio/device/pixel_format.h"

namespace gonio::drivers {

class CameraError : public DeviceError {
 public:
  explicit CameraError(const std::string& what) : DeviceError(DeviceKind::camera, what) {}
};

struct Region {
  int x = 0, y = 0, width = 0, height = 0;  // 0 x 0: the whole sensor
};

struct Frame {
  int width = 0, height = 0;
  PixelFormat format = PixelFormat::mono16;
  std::vector<std::uint16_t> pixels;  // raw values, row-major, row 0 at the top; RGB interleaved
  double exposure = 0;                // seconds
  double gain = 0;                    // dB
  std::uint64_t frame_id = 0;
  double timestamp = 0;  // seconds, the camera's clock
  // The largest raw value the sensor gives, where it is less than the format's (a 12-bit sensor
  // in 16-bit frames: 4095), so that HDR knows where it clips; 0: the format's full scale.
  int max_value = 0;
};

// What turns a camera's frames into measurements: its intrinsics and lens distortion (as
// OpenCV calibrates them, pixel centres at +0.5) for the frame size, and its radiometric scale —
// merged HDR counts per second per W m^-2 sr^-1 (per channel the same; 0: not calibrated).
struct CameraCalibration {
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::array<double, 5> distortion{};  // k1, k2, p1, p2, k3
  double counts_per_radiance = 0;
  // A colour camera's channels (red, green, blue) each see radiance through their own filter: a
  // channel's counts per radiance are counts_per_radiance times its balance (1 for every
  // channel of a monochrome camera, and where it is not measured).
  std::array<double, 3> channel_balance{1.0, 1.0, 1.0};
  // Counts per radiance of channel c of a frame of `channels` (1 or 3).
  double counts_per_radiance_of(int c, int channels) const {
    return counts_per_radiance * (channels == 3 ? channel_balance[static_cast<std::size_t>(c)] : 1.0);
  }
};

class Camera {
 public:
  virtual ~Camera() = default;
  virtual std::string id() const = 0;
  virtual void set_exposure(double seconds) = 0;
  virtual void set_gain(double decibels) = 0;
  virtual void set_format(PixelFormat format) = 0;
  virtual void set_region(const Region& region) = 0;
  // Triggers one exposure and waits for its frame; CameraError after `timeout` seconds.
  virtual Frame capture(double timeout) = 0;
  // Closes and opens the camera again with the same settings.
  virtual void reconnect() = 0;
  // A camera that knows its own calibration (a simulated one) says so; a real one is calibrated
  // on the rig, into the file [camera] calibration names.
  virtual std::optional<CameraCalibration> calibration() const { return std::nullopt; }
};

// A GigE Vision or USB3 Vision camera through Aravis (GenICam features), opened by its Aravis id
// ("Vendor-Model-Serial", or an IP address). Throws CameraError if it cannot be opened.
std::unique_ptr<Camera> open_aravis_camera(const std::string& id);

}  // namespace gonio::drivers
