// The USB lamp through libusb on a device umockdev presents (usb_lamp.umockdev: 16c0:05df, one
// interrupt OUT endpoint 0x02), its transfers checked against usb_lamp.ioctl: the interrupt
// transfers the lamp accepts (on: FF 01, half intensity: A0 80, off: FD 01). Run under
// umockdev-run, see tests/CMakeLists.txt.

#include <cstdlib>
#include <string>

#include <gtest/gtest.h>

#include "gonio/light/light.h"

namespace gonio::drivers {
namespace {

UsbLightConfig lamp() {
  UsbLightConfig c;
  c.vendor = 0x16c0;
  c.product = 0x05df;
  c.interface = 0;
  c.endpoint = 0x02;
  c.on_command = {0xff, 0x01};
  c.off_command = {0xfd, 0x01};
  c.intensity_prefix = {0xa0};
  return c;
}

TEST(UsbLight, DrivesTheMockedLampThroughLibusb) {
  if (!std::getenv("UMOCKDEV_DIR")) GTEST_SKIP() << "not running under umockdev-run";
  // Found, opened, its interface claimed; each command is the transfer the device expects.
  auto light = make_usb_light(lamp());
  light->on();
  EXPECT_EQ(light->state(), LightState::on);
  light->set_intensity(0.5);
  EXPECT_DOUBLE_EQ(light->intensity(), 0.5);
  light->off();
  EXPECT_EQ(light->state(), LightState::off);
  // A transfer the device does not take fails as a fault, by name.
  try {
    light->set_intensity(0.25);
    FAIL() << "the device took a transfer it does not expect";
  } catch (const LightError& e) {
    EXPECT_NE(std::string(e.what()).find("LIBUSB_ERROR_IO"), std::string::npos) << e.what();
  }
  EXPECT_EQ(light->state(), LightState::fault);
}

TEST(UsbLight, FindsOnlyTheDevicesThatAreThere) {
  if (!std::getenv("UMOCKDEV_DIR")) GTEST_SKIP() << "not running under umockdev-run";
  try {
    make_libusb_transport()->open(0x16c0, 0x05e0, 0);
    FAIL() << "opened a device that is not there";
  } catch (const LightError& e) {
    EXPECT_NE(std::string(e.what()).find("no USB device 16c0:05e0"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace gonio::drivers
