// The registry a rig opens its devices through: the real drivers, what is added, nothing shared.
#include "gonio/rig/device_registry.h"

#include <gtest/gtest.h>

#include "../rig_files.h"
#include "gonio/base/errors.h"
#include "gonio/motion/gantry.h"

namespace gonio::rig {
namespace {

using gonio::test::sim_rig;

TEST(DeviceRegistry, StartsWithTheRealDrivers) {
  const DeviceRegistry devices;
  EXPECT_EQ(devices.cameras(), (std::vector<std::string>{"aravis", "v4l2"}));
  EXPECT_EQ(devices.lights(), (std::vector<std::string>{"fixed", "modbus", "usb"}));
}

TEST(DeviceRegistry, AnUnknownDriverNamesTheOnesThereAre) {
  drivers::RigConfig config = sim_rig();
  config.camera.driver = "virtual";
  config.light.driver = "laser";
  drivers::Gantry gantry(config);
  const DeviceRegistry devices;
  try {
    devices.open_camera({config, gantry, nullptr});
    FAIL() << "opened a camera of no driver";
  } catch (const base::ConfigError& e) {
    EXPECT_STREQ(e.what(),
                 "no camera driver 'virtual' (there are: aravis, v4l2) (the virtual devices come with the "
                 "simulator: goniod --sim)");
  }
  try {
    devices.open_light({config, gantry, nullptr});
    FAIL() << "opened a light of no driver";
  } catch (const base::ConfigError& e) {
    EXPECT_STREQ(e.what(), "no light driver 'laser' (there are: fixed, modbus, usb)");
  }
}

TEST(DeviceRegistry, ADriverAddedStaysInItsOwnRegistry) {
  drivers::RigConfig config = sim_rig();
  config.light.driver = "bench lamp";
  drivers::Gantry gantry(config);
  DeviceRegistry with_lamp;
  int opened = 0;
  with_lamp.add_light("bench lamp", [&](const DeviceContext&) {
    ++opened;
    return drivers::make_fixed_light();
  });
  EXPECT_NE(with_lamp.open_light({config, gantry, nullptr}), nullptr);
  EXPECT_EQ(opened, 1);
  const DeviceRegistry plain;
  EXPECT_THROW(plain.open_light({config, gantry, nullptr}), base::ConfigError);
  EXPECT_EQ(opened, 1);
}

}  // namespace
}  // namespace gonio::rig
