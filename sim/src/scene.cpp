#include "gonio/sim/scene.h"

#include <cmath>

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
}

int Scene::channels() const {
  return impl_->sim.scene.material->coloured() ? 3 : 1;
}

Scene::~Scene() = default;

std::vector<float> Scene::radiance(const drivers::RigPose& pose, double lamp, int width, int height) {
  const SimConfig& sim = impl_->sim;
  const int ch = channels();
  std::vector<float> out(static_cast<std::size_t>(width) * height * ch, 0.0f);
  if (lamp <= 0.0) return out;
  // The rig works in metres, the renderer in bounding-sphere radii: scale the intensity so the
  // inverse-square falloff is the one in metres.
  const double R = sim.scene.radius;
  const geometry::ObjectFrame frame{R, sim.scene.offset};  // the camera aims at the rig's centre, not the object's
  const auto intrinsics =
      gpu::PinholeCamera::looking_at(pose.camera_in_object, sim.camera_fov, width, height);  // posed below
  const auto view = frame.camera(intrinsics, pose.camera_in_object);
  const Eigen::Vector3d light = frame.point(pose.light_in_object), eye = view.centre();
  const double intensity = lamp * sim.lamp_intensity / (R * R);
  const gpu::SurfaceImage s = impl_->renderer->surface(view, {light, intensity});

  // The truth at each pixel's own surface point: L = f(wi, wo) I cos(theta_i) / r^2.
  const SceneMaterial& material = *sim.scene.material;
  const std::size_t n = static_cast<std::size_t>(width) * height;
  for (std::size_t i = 0; i < n; ++i) {
    if (!s.object[i] || s.shadow[i]) continue;
    const Eigen::Vector3d p(s.position[3 * i], s.position[3 * i + 1], s.position[3 * i + 2]);
    const Eigen::Vector3d normal =
        Eigen::Vector3d(s.normal[3 * i], s.normal[3 * i + 1], s.normal[3 * i + 2]).normalized();
    const Eigen::Vector3d to_light = light - p;
    const double r2 = to_light.squaredNorm();
    const Eigen::Vector3d wi = to_light / std::sqrt(r2), wo = (eye - p).normalized();
    const double cos_i = wi.dot(normal);
    if (cos_i <= 0) continue;
    Eigen::Vector3d t, b;
    surface_frame(normal, t, b);
    const Rgb f = material.at(p).value({wi.dot(t), wi.dot(b), cos_i}, {wo.dot(t), wo.dot(b), wo.dot(normal)});
    const double e = intensity * cos_i / r2;
    if (ch == 1)
      out[i] = static_cast<float>(f[0] * e);
    else
      for (int c = 0; c < 3; ++c) out[3 * i + c] = static_cast<float>(f[c] * e);
  }
  return out;
}

}  // namespace gonio::sim
