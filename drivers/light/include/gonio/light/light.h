#pragma once
// The light source: on, off, intensity. A USB lamp controller through libusb (vendor and product
// id, interface, endpoint and command bytes from the configuration), a lamp switched over
// Modbus, or a fixed lamp that is always on. A lost device is a fault the caller hears of as LightError.

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "gonio/device/device_error.h"

namespace gonio::drivers {

class LightError : public DeviceError {
 public:
  explicit LightError(const std::string& what) : DeviceError(DeviceKind::light, what) {}
};

enum class LightState { off, on, fault };
const char* to_string(LightState s);

class Light {
 public:
  virtual ~Light() = default;
  virtual void on() = 0;
  virtual void off() = 0;
  virtual void set_intensity(double fraction) = 0;  // 0 ... 1
  virtual LightState state() const = 0;
  virtual double intensity() const = 0;
  // Whether off() makes it dark (a fixed lamp cannot): where not, no dark frames are taken.
  virtual bool switchable() const { return true; }
};

// A lamp that is always on at full intensity: off() and dimming are refused, so that nothing
// (a dark frame, say) silently assumes a darkness the rig cannot make.
std::unique_ptr<Light> make_fixed_light();

struct UsbLightConfig {
  std::uint16_t vendor = 0, product = 0;
  int interface = 0;
  std::uint8_t endpoint = 0x01;  // OUT endpoint for commands
  std::vector<std::uint8_t> on_command, off_command;
  std::vector<std::uint8_t> intensity_prefix;  // followed by one byte, 0 ... 255
  double timeout = 0.5;                        // seconds per transfer
};

// How commands reach the device; libusb in the field, a recording stand-in in tests.
class UsbTransport {
 public:
  virtual ~UsbTransport() = default;
  // Finds, opens and claims the device's interface. Throws LightError.
  virtual void open(std::uint16_t vendor, std::uint16_t product, int interface) = 0;
  // Sends bytes to an OUT endpoint. Throws LightError; `unplugged` says the device is gone.
  virtual void write(std::uint8_t endpoint, const std::vector<std::uint8_t>& bytes, double timeout,
                     bool* unplugged) = 0;
};

std::unique_ptr<UsbTransport> make_libusb_transport();

// A lamp behind a Modbus relay or dimmer on the rig's bus: one holding register switches it
// (1 on, 0 off), another sets its intensity (0 ... full_scale). gonio-sim simulates one.
struct ModbusLightConfig {
  int unit = 0;
  int switch_register = 0, intensity_register = 1;
  int full_scale = 1000;
};

class ModbusLink;
// Reads the lamp's present state, so that it answers before anything relies on it. Throws
// LightError; a lost link later is a fault, as LightError.
std::unique_ptr<Light> make_modbus_light(std::shared_ptr<ModbusLink> link, const ModbusLightConfig& config);
std::unique_ptr<Light> make_usb_light(const UsbLightConfig& config,
                                      std::unique_ptr<UsbTransport> transport = make_libusb_transport());

}  // namespace gonio::drivers
