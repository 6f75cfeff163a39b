#include "gonio/sim/simulated_camera.h"

#include <algorithm>

#include "gonio/sim/virtual_camera.h"
#include "gonio/sim/virtual_devices.h"
#include "gonio/sim/virtual_gige_camera.h"

namespace gonio::sim {

struct SimulatedCamera::Impl {
  SimServer& server;
  // Asked from the thread Aravis fills frames on; renders on a thread of its own.
  PoseRenderer renderer;
  std::unique_ptr<VirtualCamera> sensor;
  std::unique_ptr<VirtualGigECamera> gige;

  Impl(SimServer& s, const drivers::RigConfig& r, const SimConfig& c) : server(s), renderer(r, c) {}

  void fill(int w, int h, double exposure, double gain, drivers::PixelFormat format, std::uint16_t* out) {
    if (!sensor || sensor->sensor().width != w || sensor->sensor().height != h) {
      SensorModel model;
      model.width = w;
      model.height = h;
      sensor = std::make_unique<VirtualCamera>(model, [this](int width, int height) {
        return renderer.radiance(server.joints(), server.lamp(), width, height);
      });
    }
    sensor->set_format(format);
    sensor->set_exposure(exposure);
    sensor->set_gain(
        std::clamp(gain, 0.0, 48.0));  // the fake camera's gain feature, read as dB within the sensor's range
    const drivers::Frame f = sensor->capture(1.0);
    std::copy(f.pixels.begin(), f.pixels.end(), out);
  }
};

SimulatedCamera::SimulatedCamera(SimServer& server, const drivers::RigConfig& rig, const SimConfig& sim,
                                 const std::string& serial)
    : impl_(std::make_unique<Impl>(server, rig, sim)) {
  Impl* m = impl_.get();
  m->gige = std::make_unique<VirtualGigECamera>(serial, [m](int w, int h, double e, double g, drivers::PixelFormat f,
                                                            std::uint16_t* out) { m->fill(w, h, e, g, f, out); });
}

SimulatedCamera::~SimulatedCamera() {
  impl_->gige.reset();  // no more frames before the scene goes
}

std::string SimulatedCamera::aravis_id() const {
  return impl_->gige->aravis_id();
}

}  // namespace gonio::sim
