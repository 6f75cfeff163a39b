#pragma once
// What a camera on the gantry photographs: the object under a point light, with spatially
// varying Lafortune parameters, inverse-square falloff and cast shadows. The virtual camera of
// the simulator renders through this.

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "gonio/geometry/atlas.h"
#include "gonio/geometry/mesh.h"
#include "gonio/geometry/pinhole_camera.h"

namespace gonio::gpu {

// The camera model (geometry/pinhole_camera.h): the resampler reads real frames with the same one.
// Distortion is not rendered: the virtual camera's lens is ideal.
using geometry::PinholeCamera;

struct PointLight {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // object frame, outside the bounding sphere
  double intensity = 1.0;                              // radiant intensity, W/sr
};

struct RenderedImage {
  int width = 0, height = 0;
  std::vector<float> radiance;       // row-major, row 0 at the top; W / (m^2 sr)
  std::vector<std::uint8_t> object;  // 1 where the object covers the pixel centre
  std::vector<std::uint8_t> shadow;  // 1 where the object is there but the light does not reach
};

// What each pixel sees, for shading off the GPU (a truth no shader holds): the surface point
// and its shading normal, turned towards the camera (object frame, 3 floats a pixel, row 0 at
// the top), and the masks as RenderedImage's.
struct SurfaceImage {
  int width = 0, height = 0;
  std::vector<float> position, normal;
  std::vector<std::uint8_t> object, shadow;
};

class GlContext;

class Renderer {
 public:
  // mesh in the object frame (unit bounding sphere) and its atlas. Makes its own GL context,
  // current on the calling thread, which owns the renderer. Throws GpuError.
  Renderer(const geometry::Mesh& mesh, const geometry::SurfaceAtlas& atlas);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Lafortune parameters per atlas pixel: resolution^2 x 4 (rho_d, c_xy, c_z, N), row-major.
  // Only the atlas's texels are read; the pixels around them are filled from their neighbours.
  void set_parameters(std::span<const float> atlas_parameters);
  void set_uniform_parameters(const double beta[4]);
  RenderedImage render(const PinholeCamera& camera, const PointLight& light);
  SurfaceImage surface(const PinholeCamera& camera, const PointLight& light);

 private:
  void draw(const PinholeCamera& camera, const PointLight& light);
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gonio::gpu
