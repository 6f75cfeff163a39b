#include "gonio/sim/scene.h"

#include "gonio/geometry/atlas.h"
#include "gonio/gpu/renderer.h"
#include "gonio/sim/materials.h"

namespace gonio::sim {

struct Scene::Impl {
  SimConfig sim;
  std::unique_ptr<gpu::Renderer> renderer;
};

Scene::Scene(const SimConfig& sim) : impl_(std::make_unique<Impl>()) {
  impl_->sim = sim;
  const SceneConfig& scene = sim.scene;
  geometry::Mesh mesh = geometry::load_mesh_or_builtin(scene.mesh);
  geometry::orient_mesh(mesh, scene.up, scene.turn);
  geometry::normalise_to_unit_sphere(mesh);
  const auto atlas = geometry::build_atlas(mesh, {.resolution = 256});
  impl_->renderer = std::make_unique<gpu::Renderer>(mesh, atlas);
  impl_->renderer->set_parameters(
      parameter_map(atlas, SceneMaterial(scene.material, scene.numbers, scene.material_seed)));
}

Scene::~Scene() = default;

std::vector<float> Scene::radiance(const drivers::RigPose& pose, double lamp, int width, int height) {
  const SimConfig& sim = impl_->sim;
  if (lamp <= 0.0) return std::vector<float>(static_cast<std::size_t>(width) * height, 0.0f);
  // The rig works in metres, the renderer in bounding-sphere radii: scale the intensity so the
  // inverse-square falloff is the one in metres.
  const double R = sim.scene.radius;
  const geometry::ObjectFrame frame{R, sim.scene.offset};  // the camera aims at the rig's centre, not the object's
  const auto intrinsics =
      gpu::PinholeCamera::looking_at(pose.camera_in_object, sim.camera_fov, width, height);  // posed below
  const auto view = frame.camera(intrinsics, pose.camera_in_object);
  return impl_->renderer->render(view, {frame.point(pose.light_in_object), lamp * sim.lamp_intensity / (R * R)})
      .radiance;
}

}  // namespace gonio::sim
