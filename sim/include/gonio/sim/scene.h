#pragma once
// The simulated rig's scene: the configured mesh with its ground-truth material, scaled to the
// configured radius over the turntable, rendered for a pose of the gantry and a lamp setting in
// the rig's units (metres; the lamp's intensity in W/sr at full output).

#include <memory>
#include <vector>

#include "gonio/motion/kinematics.h"
#include "gonio/sim/sim_config.h"

namespace gonio::sim {

class Scene {
 public:
  // Loads the mesh and builds the renderer, whose GL context is current on the calling thread:
  // render on that thread. Throws std::runtime_error (a mesh that will not load, no GL).
  explicit Scene(const SimConfig& sim);
  ~Scene();
  Scene(const Scene&) = delete;
  Scene& operator=(const Scene&) = delete;

  // Radiance (W m^-2 sr^-1) of a width x height image from the camera of `pose`, with the lamp at
  // `lamp` (0 off ... 1 full) of its intensity; row 0 at the top, channels() values a pixel
  // (red, green, blue where there are three). The material's truth is evaluated at each pixel's
  // surface point.
  std::vector<float> radiance(const drivers::RigPose& pose, double lamp, int width, int height);
  // 3 where the material is coloured, else 1.
  int channels() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gonio::sim
