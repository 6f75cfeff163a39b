#include "gonio/device/device_error.h"

namespace gonio::drivers {

const char* DeviceError::device() const {
  switch (kind_) {
    case DeviceKind::motion:
      return "motion";
    case DeviceKind::link:
      return "no answer from the rig";
    case DeviceKind::camera:
      return "camera";
    case DeviceKind::light:
      return "light";
  }
  return "device";
}

}  // namespace gonio::drivers
