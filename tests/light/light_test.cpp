// Lights: the fixed lamp, and the USB lamp through a recording transport and through libusb.

#include "gonio/light/light.h"

#include <cmath>

#include <gtest/gtest.h>

namespace gonio::drivers {
namespace {

// Records what would go over the wire; can be unplugged.
struct Recorder : UsbTransport {
  struct Shared {
    std::vector<std::pair<std::uint8_t, std::vector<std::uint8_t>>> sent;
    bool opened = false, unplugged = false;
  };
  std::shared_ptr<Shared> s = std::make_shared<Shared>();
  void open(std::uint16_t vendor, std::uint16_t product, int interface) override {
    EXPECT_EQ(vendor, 0x16c0);
    EXPECT_EQ(product, 0x05df);
    EXPECT_EQ(interface, 0);
    s->opened = true;
  }
  void write(std::uint8_t endpoint, const std::vector<std::uint8_t>& bytes, double, bool* unplugged) override {
    *unplugged = s->unplugged;
    if (s->unplugged) throw LightError("LIBUSB_ERROR_NO_DEVICE");
    s->sent.emplace_back(endpoint, bytes);
  }
};

UsbLightConfig config() {
  UsbLightConfig c;
  c.vendor = 0x16c0;
  c.product = 0x05df;
  c.endpoint = 0x02;
  c.on_command = {0xff, 0x01};
  c.off_command = {0xfd, 0x01};
  c.intensity_prefix = {0xa0};
  return c;
}

TEST(Light, FixedLampIsAlwaysOn) {
  auto lamp = make_fixed_light();
  lamp->on();
  EXPECT_EQ(lamp->state(), LightState::on);
  EXPECT_THROW(lamp->off(), LightError);
  EXPECT_THROW(lamp->set_intensity(0.5), LightError);
  lamp->set_intensity(1.0);
  EXPECT_EQ(lamp->intensity(), 1.0);
}

TEST(Light, UsbLampSendsTheConfiguredCommands) {
  auto transport = std::make_unique<Recorder>();
  auto shared = transport->s;
  auto lamp = make_usb_light(config(), std::move(transport));
  EXPECT_TRUE(shared->opened);
  EXPECT_EQ(lamp->state(), LightState::off);
  lamp->on();
  lamp->set_intensity(0.5);
  lamp->off();
  ASSERT_EQ(shared->sent.size(), 3u);
  EXPECT_EQ(shared->sent[0].first, 0x02);
  EXPECT_EQ(shared->sent[0].second, (std::vector<std::uint8_t>{0xff, 0x01}));
  EXPECT_EQ(shared->sent[1].second, (std::vector<std::uint8_t>{0xa0, 128}));
  EXPECT_EQ(shared->sent[2].second, (std::vector<std::uint8_t>{0xfd, 0x01}));
  EXPECT_EQ(lamp->state(), LightState::off);
  EXPECT_THROW(lamp->set_intensity(1.5), LightError);
  EXPECT_THROW(lamp->set_intensity(NAN), LightError);
  EXPECT_EQ(shared->sent.size(), 3u);  // refused before the wire
}

TEST(Light, UnpluggingIsAFault) {
  auto transport = std::make_unique<Recorder>();
  auto shared = transport->s;
  auto lamp = make_usb_light(config(), std::move(transport));
  lamp->on();
  shared->unplugged = true;
  try {
    lamp->off();
    FAIL() << "no error";
  } catch (const LightError& e) {
    EXPECT_NE(std::string(e.what()).find("unplugged while switching off"), std::string::npos) << e.what();
  }
  EXPECT_EQ(lamp->state(), LightState::fault);
}

TEST(Light, LibusbSaysWhichDeviceIsMissing) {
  UsbLightConfig c = config();
  c.vendor = 0x1209;  // pid.codes test ids: no such device here
  c.product = 0x0001;
  try {
    make_usb_light(c);
    FAIL() << "opened a device that is not there";
  } catch (const LightError& e) {
    const std::string m = e.what();
    EXPECT_TRUE(m.find("no USB device 1209:0001") != std::string::npos ||
                m.find("cannot start libusb") != std::string::npos)
        << m;
  }
}

}  // namespace
}  // namespace gonio::drivers
