#pragma once
// The one base of every device's failure (motion, the rig's link, a camera, a light): the engine,
// the API and the tool catch it once and name the device from it. A device error is a state a
// person clears, never the end of the process.

#include <stdexcept>
#include <string>

namespace gonio::drivers {

enum class DeviceKind { motion, link, camera, light };

class DeviceError : public std::runtime_error {
 public:
  DeviceError(DeviceKind kind, const std::string& what) : std::runtime_error(what), kind_(kind) {}
  DeviceKind kind() const { return kind_; }
  // How a fault's message names the device: "motion", "no answer from the rig", "camera", "light".
  const char* device() const;
  // A camera or a light that failed is opened afresh before it is used again.
  bool reopen() const { return kind_ == DeviceKind::camera || kind_ == DeviceKind::light; }

 private:
  DeviceKind kind_;
};

}  // namespace gonio::drivers
