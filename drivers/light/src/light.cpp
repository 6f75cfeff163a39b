#include "gonio/light/light.h"

#include <libusb.h>

#include <cmath>
#include <sstream>

namespace gonio::drivers {

const char* to_string(LightState s) {
  switch (s) {
    case LightState::off:
      return "off";
    case LightState::on:
      return "on";
    case LightState::fault:
      return "fault";
  }
  return "?";
}

namespace {

class FixedLight final : public Light {
 public:
  void on() override {}
  void off() override { throw LightError("this rig's lamp is always on: it cannot be switched off"); }
  void set_intensity(double f) override {
    if (f != 1.0) throw LightError("this rig's lamp is always on at full intensity");
  }
  LightState state() const override { return LightState::on; }
  double intensity() const override { return 1.0; }
  bool switchable() const override { return false; }
};

std::string hex(std::uint16_t v) {
  std::ostringstream s;
  s << std::hex;
  s.width(4);
  s.fill('0');
  s << v;
  return s.str();
}

class UsbLight final : public Light {
 public:
  UsbLight(UsbLightConfig c, std::unique_ptr<UsbTransport> t) : c_(std::move(c)), t_(std::move(t)) {
    if (c_.on_command.empty() || c_.off_command.empty()) throw LightError("the USB light needs on and off commands");
    t_->open(c_.vendor, c_.product, c_.interface);
  }
  void on() override {
    send(c_.on_command, "switching on");
    state_ = LightState::on;
  }
  void off() override {
    send(c_.off_command, "switching off");
    state_ = LightState::off;
  }
  void set_intensity(double f) override {
    if (!(f >= 0.0 && f <= 1.0)) throw LightError("the light's intensity must lie in [0, 1]");
    if (c_.intensity_prefix.empty()) throw LightError("this USB light cannot be dimmed (no intensity command)");
    std::vector<std::uint8_t> cmd = c_.intensity_prefix;
    cmd.push_back(static_cast<std::uint8_t>(std::lround(f * 255.0)));
    send(cmd, "setting the intensity");
    intensity_ = f;
  }
  LightState state() const override { return state_; }
  double intensity() const override { return intensity_; }

 private:
  void send(const std::vector<std::uint8_t>& bytes, const char* what) {
    bool unplugged = false;
    try {
      t_->write(c_.endpoint, bytes, c_.timeout, &unplugged);
    } catch (const LightError& e) {
      state_ = LightState::fault;
      throw LightError(std::string(unplugged ? "the light was unplugged while " : "the light failed while ") + what +
                       ": " + e.what());
    }
  }
  UsbLightConfig c_;
  std::unique_ptr<UsbTransport> t_;
  LightState state_ = LightState::off;
  double intensity_ = 1.0;
};

class LibusbTransport final : public UsbTransport {
 public:
  LibusbTransport() {
    if (libusb_init(&ctx_) != 0) throw LightError("cannot start libusb");
  }
  ~LibusbTransport() override {
    close();
    libusb_exit(ctx_);
  }
  void open(std::uint16_t vendor, std::uint16_t product, int interface) override {
    close();
    handle_ = libusb_open_device_with_vid_pid(ctx_, vendor, product);
    const std::string id = hex(vendor) + ":" + hex(product);
    if (!handle_) throw LightError("no USB device " + id + " (not plugged in, or no permission to open it)");
    const std::string which = "interface " + std::to_string(interface) + " of USB device " + id;
    interface_ = interface;  // what close() releases and hands back
    // A lamp controller is often a HID device the kernel has bound: take it over only then, and
    // hand it back on close.
    if (libusb_kernel_driver_active(handle_, interface) == 1) {
      if (const int rc = libusb_detach_kernel_driver(handle_, interface); rc != 0) {
        close();
        throw LightError("cannot detach the kernel's driver from " + which + ": " + libusb_error_name(rc));
      }
      reattach_ = true;
    }
    if (const int rc = libusb_claim_interface(handle_, interface); rc != 0) {
      close();
      throw LightError("cannot claim " + which + ": " + libusb_error_name(rc));
    }
    claimed_ = true;
  }
  void write(std::uint8_t endpoint, const std::vector<std::uint8_t>& bytes, double timeout, bool* unplugged) override {
    int sent = 0;
    const int rc = libusb_interrupt_transfer(handle_, endpoint, const_cast<unsigned char*>(bytes.data()),
                                             static_cast<int>(bytes.size()), &sent,
                                             static_cast<unsigned>(std::lround(timeout * 1000)));
    if (unplugged) *unplugged = rc == LIBUSB_ERROR_NO_DEVICE;
    if (rc != 0) throw LightError(libusb_error_name(rc));
    if (sent != static_cast<int>(bytes.size()))
      throw LightError("sent " + std::to_string(sent) + " of " + std::to_string(bytes.size()) + " bytes");
  }

 private:
  void close() {
    if (!handle_) return;
    if (claimed_) libusb_release_interface(handle_, interface_);
    if (reattach_) libusb_attach_kernel_driver(handle_, interface_);
    libusb_close(handle_);
    handle_ = nullptr;
    claimed_ = reattach_ = false;
  }

  libusb_context* ctx_ = nullptr;
  libusb_device_handle* handle_ = nullptr;
  int interface_ = 0;
  bool claimed_ = false, reattach_ = false;
};

}  // namespace

std::unique_ptr<Light> make_fixed_light() {
  return std::make_unique<FixedLight>();
}
std::unique_ptr<UsbTransport> make_libusb_transport() {
  return std::make_unique<LibusbTransport>();
}
std::unique_ptr<Light> make_usb_light(const UsbLightConfig& config, std::unique_ptr<UsbTransport> transport) {
  return std::make_unique<UsbLight>(config, std::move(transport));
}

}  // namespace gonio::drivers
