#include "gonio/drivers/devices.h"

#include <map>
#include <mutex>

#include "gonio/drivers/gantry.h"
#include "gonio/drivers/v4l2_camera.h"

namespace gonio::drivers {

namespace {

template <class Factory>
struct Table {
  std::mutex mutex;
  std::map<std::string, Factory> factories;
};

std::unique_ptr<Camera> with_region(std::unique_ptr<Camera> camera, const CameraConfig& c) {
  camera->set_region({0, 0, c.width, c.height});
  return camera;
}

Table<CameraFactory>& cameras() {
  static Table<CameraFactory> t{
      {},
      {{"aravis",
        [](const DeviceContext& d) { return with_region(open_aravis_camera(d.rig.camera.id), d.rig.camera); }},
       {"v4l2", [](const DeviceContext& d) { return with_region(open_v4l2_camera(d.rig.camera.id), d.rig.camera); }}}};
  return t;
}

Table<LightFactory>& lights() {
  static Table<LightFactory> t{{},
                               {{"fixed", [](const DeviceContext&) { return make_fixed_light(); }},
                                {"usb",
                                 [](const DeviceContext& d) {
                                   const LightConfig& l = d.rig.light;
                                   UsbLightConfig u;
                                   u.vendor = l.vendor;
                                   u.product = l.product;
                                   u.interface = l.interface;
                                   u.endpoint = static_cast<std::uint8_t>(l.endpoint);
                                   u.on_command = l.on_command;
                                   u.off_command = l.off_command;
                                   u.intensity_prefix = l.intensity_prefix;
                                   return make_usb_light(u);
                                 }},
                                {"modbus", [](const DeviceContext& d) {
                                   const LightConfig& l = d.rig.light;
                                   return make_modbus_light(
                                       d.gantry.shared_link(),
                                       {l.unit, l.switch_register, l.intensity_register, l.intensity_full_scale});
                                 }}}};
  return t;
}

template <class Factory>
std::vector<std::string> names(Table<Factory>& t) {
  std::lock_guard lock(t.mutex);
  std::vector<std::string> out;
  for (const auto& [name, f] : t.factories) out.push_back(name);
  return out;
}

template <class Factory>
Factory find(Table<Factory>& t, const std::string& kind, const std::string& driver) {
  {
    std::lock_guard lock(t.mutex);
    if (auto it = t.factories.find(driver); it != t.factories.end()) return it->second;
  }
  std::string known;
  for (const auto& n : names(t)) known += (known.empty() ? "" : ", ") + n;
  std::string hint = driver == "virtual" ? " (the virtual devices come with the simulator: goniod --sim)" : "";
  throw ConfigError("no " + kind + " driver '" + driver + "' (there are: " + known + ")" + hint);
}

}  // namespace

void register_camera_driver(const std::string& name, CameraFactory factory) {
  std::lock_guard lock(cameras().mutex);
  cameras().factories[name] = std::move(factory);
}

void register_light_driver(const std::string& name, LightFactory factory) {
  std::lock_guard lock(lights().mutex);
  lights().factories[name] = std::move(factory);
}

std::vector<std::string> camera_drivers() {
  return names(cameras());
}
std::vector<std::string> light_drivers() {
  return names(lights());
}

std::unique_ptr<Camera> open_camera(const DeviceContext& d) {
  auto camera = find(cameras(), "camera", d.rig.camera.driver)(d);
  camera->set_format(d.rig.camera.format);
  camera->set_gain(d.rig.camera.gain);
  return camera;
}

std::unique_ptr<Light> open_light(const DeviceContext& d) {
  return find(lights(), "light", d.rig.light.driver)(d);
}

}  // namespace gonio::drivers
