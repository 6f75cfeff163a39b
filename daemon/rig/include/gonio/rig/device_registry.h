#pragma once
// Cameras and lights made by driver name, the way libcamera finds its pipeline handlers: a
// registry starts with the real drivers ("aravis", "v4l2"; "fixed", "usb", "modbus"), the
// simulator adds its virtual ones (sim::add_virtual_devices) to the registry it hands the rig,
// and nothing that opens a rig's devices names a driver in code.

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "gonio/device/rig_config.h"
#include "gonio/imaging/camera.h"
#include "gonio/light/light.h"

namespace gonio::drivers {
class Gantry;
}  // namespace gonio::drivers

namespace gonio::rig {

// What a driver may use to open its device: the rig's configuration, its gantry (the Modbus
// link of a lamp on the bus; a simulated camera's pose) and, for cameras, the rig's light.
struct DeviceContext {
  const drivers::RigConfig& rig;
  drivers::Gantry& gantry;
  drivers::Light* light = nullptr;
};

using CameraFactory = std::function<std::unique_ptr<drivers::Camera>(const DeviceContext&)>;
using LightFactory = std::function<std::unique_ptr<drivers::Light>(const DeviceContext&)>;

class DeviceRegistry {
 public:
  // The real drivers.
  DeviceRegistry();

  // Adds a driver, or replaces the one of that name.
  void add_camera(const std::string& name, CameraFactory factory);
  void add_light(const std::string& name, LightFactory factory);
  std::vector<std::string> cameras() const;
  std::vector<std::string> lights() const;

  // Opens the configured device with the driver of its name. Throws ConfigError naming the
  // drivers there are for an unknown one, or the driver's error (CameraError, LightError).
  std::unique_ptr<drivers::Camera> open_camera(const DeviceContext& context) const;
  std::unique_ptr<drivers::Light> open_light(const DeviceContext& context) const;

 private:
  std::map<std::string, CameraFactory> cameras_;
  std::map<std::string, LightFactory> lights_;
};

}  // namespace gonio::rig
