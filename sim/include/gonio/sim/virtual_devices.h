#pragma once
// The simulator's devices for a rig in process, registered by driver name beside the real ones
// (rig/device_registry.h): the "virtual" camera renders the rig's scene from where the gantry's
// arms are, lit as the rig's light is, whenever it captures; the "virtual" light is a lamp on
// the light arm that switches and dims in process.

#include <condition_variable>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "gonio/motion/kinematics.h"
#include "gonio/rig/device_registry.h"
#include "gonio/sim/sim_config.h"

namespace gonio::sim {

class Scene;

// The rig's scene rendered for a pose and a lamp setting, rendered again only when either
// changed. The scene and its GL context live on a thread of the renderer's own, made at the first
// request and ended with the renderer, whichever threads ask: a GL context is freed only on the
// thread it is current on (one made afresh for each scan's acquisition thread stayed behind,
// ~40 MB with Mesa's llvmpipe, once that thread had gone).
class PoseRenderer {
 public:
  PoseRenderer(const drivers::RigConfig& rig, SimConfig sim);
  ~PoseRenderer();
  PoseRenderer(const PoseRenderer&) = delete;
  PoseRenderer& operator=(const PoseRenderer&) = delete;

  // Radiance of a width x height image (W m^-2 sr^-1) with the lamp at `lamp` (0 ... 1). One
  // caller at a time; throws what the scene throws (gpu::GpuError without a GL context).
  const std::vector<float>& radiance(const drivers::Joints& joints, double lamp, int width, int height);

 private:
  void serve();  // the render thread

  SimConfig sim_;
  drivers::GantryKinematics kinematics_;
  std::mutex mutex_;  // guards the request and the answer
  std::condition_variable changed_;
  std::function<void()> request_;  // what the render thread does next
  bool done_ = false, stop_ = false;
  std::exception_ptr failure_;
  std::thread thread_;
  std::unique_ptr<Scene> scene_;  // the render thread's alone
  drivers::Joints rendered_at_;
  double rendered_lamp_ = -1;
  int width_ = 0, height_ = 0;
  std::vector<float> radiance_;
};

class SimServer;
// Adds the "virtual" camera (photographing `sim`'s scene) and the "virtual" light to `devices`.
// With a server, the camera times out while the server says it has failed
// (SimServer::camera_fault); each camera holds the server.
void add_virtual_devices(rig::DeviceRegistry& devices, const SimConfig& sim,
                         std::shared_ptr<const SimServer> server = nullptr);

}  // namespace gonio::sim
