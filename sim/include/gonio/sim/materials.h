#pragma once
// Ground-truth materials of the simulated objects: named Lafortune parameters, and how a scene
// spreads them over an object's surface — as a function of the surface point's position, so the
// truth is known at any atlas's texels (the fit's check compares against it).

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "gonio/geometry/atlas.h"

namespace gonio::sim {

struct Material {
  std::string name;
  std::array<double, 4> beta;  // rho_d, c_xy, c_z, N
};

// "clay" (matte, a faint broad lobe), "paint" (glossy: a sharp, strong highlight), "metal"
// (little diffuse, a strong lobe).
const std::vector<Material>& bundled_materials();
// The names a scene's material may take: the bundled ones, "mixed" and "patches".
bool is_scene_material(const std::string& name);

// A scene's material: a bundled name for the whole object, "mixed" (paint above the object's
// equator, clay below), "patches" (kPatches distinct materials drawn from `seed`: rho_d in
// [0.05, 0.6), N in [3, 80), the highlight's peak c^N in [0.1, 2); each on the part of the
// surface nearest its random centre direction), or four numbers (`numbers`, with
// an empty name).
struct SceneMaterial {
  static constexpr int kPatches = 4;
  std::string name = "mixed";
  std::vector<double> numbers;
  std::uint64_t seed = 1;

  // Throws std::invalid_argument for an unknown name or numbers that are not four.
  explicit SceneMaterial(std::string name, std::vector<double> numbers = {}, std::uint64_t seed = 1);
  // The parameters at an object-frame point (unit bounding sphere).
  std::array<double, 4> at(const Eigen::Vector3d& position) const;

 private:
  std::vector<Eigen::Vector3d> centres_;
  std::vector<std::array<double, 4>> patches_;
};

// Lafortune parameters per atlas pixel (resolution^2 x 4, row-major; 0 where no texel).
std::vector<float> parameter_map(const geometry::SurfaceAtlas& atlas, const SceneMaterial& material);

}  // namespace gonio::sim
