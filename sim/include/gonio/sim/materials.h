#pragma once
// Ground-truth materials of the simulated objects: BRDFs (reflectance.h, merl.h) and how a scene
// spreads them over an object's surface, as a function of the surface point's position, so the
// truth is known exactly wherever the camera looks (a border is as sharp as the camera resolves)
// and at any atlas's texels (the fit's checks compare against it).

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "gonio/geometry/atlas.h"
#include "gonio/sim/reflectance.h"

namespace gonio::sim {

struct Material {
  std::string name;
  std::array<double, 4> beta;  // rho_d, c_xy, c_z, N
};

// "clay" (matte, a faint broad lobe), "paint" (glossy: a sharp, strong highlight), "metal"
// (little diffuse, a strong lobe). All three are the fit's own model in its prior's shape
// (|c_xy| = c_z): the truths the fit does not assume are the other forms below.
const std::vector<Material>& bundled_materials();

// The tangent frame a truth is evaluated in at a unit normal (object frame): the tangent along
// the lines of latitude about the object's up axis (z), so an anisotropic truth's grain runs
// round the turntable's axis; at the poles, along x.
void surface_frame(const Eigen::Vector3d& normal, Eigen::Vector3d& tangent, Eigen::Vector3d& bitangent);

// The fit's own model from four numbers (rho_d, c_xy, c_z, N), each checked: rho_d in [0, 1]
// (f's constant term in 1/sr; the bound is the project's convention for its parameters, not an
// albedo's: clay's 0.55 reflects 1.73 times an albedo of 1), c_z >= 0 (a lobe not negative
// towards the normal), N in (0, 10000]. Throws std::invalid_argument naming the one out of range.
std::shared_ptr<const LafortuneBrdf> one_lobe_material(const std::vector<double>& numbers);

class SceneMaterial {
 public:
  static constexpr int kPatches = 4;
  // One BRDF over the whole surface.
  static SceneMaterial uniform(std::shared_ptr<const Brdf> brdf, std::string description);
  // `above` where the object-frame z >= 0, `below` elsewhere.
  static SceneMaterial mixed(std::shared_ptr<const Brdf> above, std::shared_ptr<const Brdf> below,
                             std::string description);
  // Each BRDF on the part of the surface nearest its centre, a random direction drawn from `seed`.
  static SceneMaterial patches(std::vector<std::shared_ptr<const Brdf>> brdfs, std::uint64_t seed,
                               std::string description);
  // A bundled name; "mixed" (paint above the equator, clay below); "patches" (kPatches distinct
  // one-lobe materials drawn from `seed`: rho_d in [0.05, 0.6), N in [3, 80), the highlight's peak
  // c^N in [0.1, 2)). Throws std::invalid_argument for another name.
  static SceneMaterial named(const std::string& name, std::uint64_t seed = 1);
  // Four numbers (one_lobe_material) over the whole surface.
  static SceneMaterial numbers(const std::vector<double>& numbers);

  // The BRDF at an object-frame point (unit bounding sphere).
  const Brdf& at(const Eigen::Vector3d& position) const;
  bool coloured() const;
  // What the configuration said, for logs and reports ("mixed", "ggx", "[0.3, -0.8, 0.8, 10]").
  const std::string& description() const { return description_; }

 private:
  SceneMaterial() = default;
  std::vector<std::shared_ptr<const Brdf>> brdfs_;
  std::vector<Eigen::Vector3d> centres_;  // patches: one per BRDF; mixed and uniform: none
  std::string description_;
};

// Lafortune parameters per atlas pixel (resolution^2 x 4, row-major; 0 where no texel), where
// every region is the fit's one-lobe model; std::invalid_argument otherwise.
std::vector<float> parameter_map(const geometry::SurfaceAtlas& atlas, const SceneMaterial& material);

}  // namespace gonio::sim
