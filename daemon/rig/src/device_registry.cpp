#include "gonio/rig/device_registry.h"

#include "gonio/imaging/v4l2_camera.h"
#include "gonio/motion/gantry.h"

namespace gonio::rig {

namespace {

std::unique_ptr<drivers::Camera> with_region(std::unique_ptr<drivers::Camera> camera, const drivers::CameraConfig& c) {
  camera->set_region({0, 0, c.width, c.height});
  return camera;
}

std::unique_ptr<drivers::Light> open_usb_light(const drivers::LightConfig& l) {
  drivers::UsbLightConfig u;
  u.vendor = l.vendor;
  u.product = l.product;
  u.interface = l.interface;
  u.endpoint = static_cast<std::uint8_t>(l.endpoint);
  u.on_command = l.on_command;
  u.off_command = l.off_command;
  u.intensity_prefix = l.intensity_prefix;
  return drivers::make_usb_light(u);
}

template <class Factory>
std::vector<std::string> names(const std::map<std::string, Factory>& factories) {
  std::vector<std::string> out;
  for (const auto& [name, f] : factories) out.push_back(name);
  return out;
}

template <class Factory>
const Factory& find(const std::map<std::string, Factory>& factories, const std::string& kind,
                    const std::string& driver) {
  if (auto it = factories.find(driver); it != factories.end()) return it->second;
  std::string known;
  for (const auto& n : names(factories)) known += (known.empty() ? "" : ", ") + n;
  std::string hint = driver == "virtual" ? " (the virtual devices come with the simulator: goniod --sim)" : "";
  throw base::ConfigError("no " + kind + " driver '" + driver + "' (there are: " + known + ")" + hint);
}

}  // namespace

DeviceRegistry::DeviceRegistry() {
  add_camera("aravis", [](const DeviceContext& d) {
    return with_region(drivers::open_aravis_camera(d.rig.camera.id), d.rig.camera);
  });
  add_camera("v4l2", [](const DeviceContext& d) {
    return with_region(drivers::open_v4l2_camera(d.rig.camera.id), d.rig.camera);
  });
  add_light("fixed", [](const DeviceContext&) { return drivers::make_fixed_light(); });
  add_light("usb", [](const DeviceContext& d) { return open_usb_light(d.rig.light); });
  add_light("modbus", [](const DeviceContext& d) {
    const drivers::LightConfig& l = d.rig.light;
    return drivers::make_modbus_light(d.gantry.shared_link(),
                                      {l.unit, l.switch_register, l.intensity_register, l.intensity_full_scale});
  });
}

void DeviceRegistry::add_camera(const std::string& name, CameraFactory factory) {
  cameras_[name] = std::move(factory);
}
void DeviceRegistry::add_light(const std::string& name, LightFactory factory) {
  lights_[name] = std::move(factory);
}
std::vector<std::string> DeviceRegistry::cameras() const {
  return names(cameras_);
}
std::vector<std::string> DeviceRegistry::lights() const {
  return names(lights_);
}

std::unique_ptr<drivers::Camera> DeviceRegistry::open_camera(const DeviceContext& d) const {
  auto camera = find(cameras_, "camera", d.rig.camera.driver)(d);
  camera->set_format(d.rig.camera.format);
  camera->set_gain(d.rig.camera.gain);
  return camera;
}

std::unique_ptr<drivers::Light> DeviceRegistry::open_light(const DeviceContext& d) const {
  return find(lights_, "light", d.rig.light.driver)(d);
}

}  // namespace gonio::rig
