#include "gonio/sim/scene.h"

#include "gonio/gpu/renderer.h"
#include "gonio/planner/atlas.h"
#include "gonio/sim/materials.h"

namespace gonio::sim {

struct Scene::Impl {
  drivers::RigConfig rig;
  std::unique_ptr<gpu::Renderer> renderer;
};

Scene::Scene(const drivers::RigConfig& rig) : impl_(std::make_unique<Impl>()) {
  impl_->rig = rig;
  planner::Mesh mesh = planner::load_mesh_or_builtin(rig.scene.mesh);
  planner::orient_mesh(mesh, planner::parse_up_axis(rig.scene.up), rig.scene.turn);
  planner::normalise_to_unit_sphere(mesh);
  const auto atlas = planner::build_atlas(mesh, {.resolution = 256});
  impl_->renderer = std::make_unique<gpu::Renderer>(mesh, atlas);
  impl_->renderer->set_parameters(parameter_map(atlas, rig.scene.material, rig.scene.numbers));
}

Scene::~Scene() = default;

std::vector<float> Scene::radiance(const drivers::RigPose& pose, double lamp, int width, int height) {
  const drivers::RigConfig& rig = impl_->rig;
  if (lamp <= 0.0) return std::vector<float>(static_cast<std::size_t>(width) * height, 0.0f);
  // The rig works in metres, the renderer in bounding-sphere radii: scale the intensity so the
  // inverse-square falloff is the one in metres.
  const double R = rig.scene.radius;
  const auto view = gpu::PinholeCamera::looking_at(pose.camera_in_object / R, rig.camera.fov, width, height);
  return impl_->renderer->render(view, {pose.light_in_object / R, lamp * rig.light.intensity / (R * R)}).radiance;
}

}  // namespace gonio::sim
