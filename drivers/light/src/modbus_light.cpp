#include <cmath>

#include "gonio/light/light.h"
#include "gonio/motion/modbus_link.h"

namespace gonio::drivers {

namespace {

class ModbusLight final : public Light {
 public:
  ModbusLight(std::shared_ptr<ModbusLink> link, ModbusLightConfig c) : link_(std::move(link)), c_(c) {
    if (c_.full_scale < 1 || c_.full_scale > 65535)
      throw LightError("the Modbus lamp's full scale must lie in [1, 65535]");
    std::uint16_t on = 0, level = 0;
    try {
      link_->read(c_.unit, c_.switch_register, 1, &on);
      link_->read(c_.unit, c_.intensity_register, 1, &level);
    } catch (const LinkError& e) {
      throw LightError(where() + " does not answer: " + e.what());
    }
    state_ = on ? LightState::on : LightState::off;
    intensity_ = std::min(1.0, static_cast<double>(level) / c_.full_scale);
  }
  void on() override {
    write(c_.switch_register, 1, "switching on");
    state_ = LightState::on;
  }
  void off() override {
    write(c_.switch_register, 0, "switching off");
    state_ = LightState::off;
  }
  void set_intensity(double f) override {
    if (!(f >= 0.0 && f <= 1.0)) throw LightError("the light's intensity must lie in [0, 1]");
    write(c_.intensity_register, static_cast<std::uint16_t>(std::lround(f * c_.full_scale)), "setting the intensity");
    intensity_ = f;
  }
  LightState state() const override { return state_; }
  double intensity() const override { return intensity_; }

 private:
  std::string where() const { return "the lamp on Modbus unit " + std::to_string(c_.unit); }
  void write(int address, std::uint16_t value, const char* what) {
    try {
      link_->write(c_.unit, address, 1, &value);
    } catch (const LinkError& e) {
      state_ = LightState::fault;
      throw LightError(where() + ": " + what + " failed: " + e.what());
    }
  }

  std::shared_ptr<ModbusLink> link_;
  ModbusLightConfig c_;
  LightState state_ = LightState::off;
  double intensity_ = 1.0;
};

}  // namespace

std::unique_ptr<Light> make_modbus_light(std::shared_ptr<ModbusLink> link, const ModbusLightConfig& config) {
  return std::make_unique<ModbusLight>(std::move(link), config);
}

}  // namespace gonio::drivers
