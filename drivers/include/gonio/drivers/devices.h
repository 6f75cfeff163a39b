#pragma once
// Cameras and lights made by driver name, the way libcamera finds its pipeline handlers: the
// real drivers ("aravis", "v4l2"; "fixed", "usb", "modbus") register here, and the simulator
// registers its virtual ones (sim::register_devices) into the same table, so nothing that opens
// a rig's devices names a driver in code.

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "gonio/drivers/camera.h"
#include "gonio/drivers/light.h"
#include "gonio/drivers/rig_config.h"

namespace gonio::drivers {

class Gantry;

// What a driver may use to open its device: the rig's configuration, its gantry (the Modbus
// link of a lamp on the bus; a simulated camera's pose) and, for cameras, the rig's light.
struct DeviceContext {
  const RigConfig& rig;
  Gantry& gantry;
  Light* light = nullptr;
};

using CameraFactory = std::function<std::unique_ptr<Camera>(const DeviceContext&)>;
using LightFactory = std::function<std::unique_ptr<Light>(const DeviceContext&)>;

// Adds or replaces a driver. Thread-safe.
void register_camera_driver(const std::string& name, CameraFactory factory);
void register_light_driver(const std::string& name, LightFactory factory);
std::vector<std::string> camera_drivers();
std::vector<std::string> light_drivers();

// Opens the configured device with the driver of its name. Throws ConfigError naming the
// drivers there are for an unknown one, or the driver's error (CameraError, LightError).
std::unique_ptr<Camera> open_camera(const DeviceContext& context);
std::unique_ptr<Light> open_light(const DeviceContext& context);

}  // namespace gonio::drivers
