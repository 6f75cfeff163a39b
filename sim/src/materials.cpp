#include "gonio/sim/materials.h"

#include <cmath>
#include <random>
#include <stdexcept>

namespace gonio::sim {

const std::vector<Material>& bundled_materials() {
  static const std::vector<Material> m = {
      {"clay", {0.55, -0.25, 0.25, 2.0}},
      {"paint", {0.20, -1.0, 1.0, 60.0}},
      {"metal", {0.05, -1.05, 1.05, 120.0}},
  };
  return m;
}

bool is_scene_material(const std::string& name) {
  if (name == "mixed" || name == "patches") return true;
  for (const auto& m : bundled_materials())
    if (m.name == name) return true;
  return false;
}

namespace {
const Material& named(const std::string& name) {
  for (const auto& m : bundled_materials())
    if (m.name == name) return m;
  throw std::invalid_argument("no material '" + name + "' (clay, paint, metal, mixed, patches, or four numbers)");
}

// Uniform in [lo, hi) from the generator's raw bits (the same on every platform, unlike
// std::uniform_real_distribution).
double uniform(std::mt19937_64& rng, double lo, double hi) {
  return lo + (hi - lo) * static_cast<double>(rng() >> 11) * 0x1.0p-53;
}
}  // namespace

SceneMaterial::SceneMaterial(std::string n, std::vector<double> numbers_, std::uint64_t s)
    : name(std::move(n)), numbers(std::move(numbers_)), seed(s) {
  if (name.empty()) {
    if (numbers.size() != 4) throw std::invalid_argument("a material takes rho_d, c_xy, c_z, N");
  } else if (name == "patches") {
    // Distinct materials: diffuse from dark to bright, lobes from broad to sharp, each patch's
    // centre a random direction.
    std::mt19937_64 rng(seed);
    for (int k = 0; k < kPatches; ++k) {
      Eigen::Vector3d c;
      do c = {uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1)};
      while (c.squaredNorm() > 1.0 || c.squaredNorm() < 1e-4);
      centres_.push_back(c.normalized());
      // The lobe by its peak (c^N at the mirror direction, 0.1 to 2) and sharpness: every patch's
      // highlight shows.
      const double rho = uniform(rng, 0.05, 0.6), n = uniform(rng, 3.0, 80.0), peak = uniform(rng, 0.1, 2.0);
      const double lobe = std::pow(peak, 1.0 / n);
      patches_.push_back({rho, -lobe, lobe, n});
    }
  } else if (name != "mixed") {
    named(name);  // throws for an unknown one
  }
}

std::array<double, 4> SceneMaterial::at(const Eigen::Vector3d& p) const {
  if (name.empty()) return {numbers[0], numbers[1], numbers[2], numbers[3]};
  if (name == "mixed") return named(p.z() >= 0 ? "paint" : "clay").beta;
  if (name == "patches") {
    std::size_t best = 0;
    for (std::size_t k = 1; k < centres_.size(); ++k)
      if (centres_[k].dot(p) > centres_[best].dot(p)) best = k;
    return patches_[best];
  }
  return named(name).beta;
}

std::vector<float> parameter_map(const geometry::SurfaceAtlas& atlas, const SceneMaterial& material) {
  const int R = atlas.resolution;
  std::vector<float> map(static_cast<std::size_t>(R) * R * 4, 0.0f);
  for (const auto& t : atlas.texels) {
    const auto b = material.at(t.position);
    for (int c = 0; c < 4; ++c) map[(static_cast<std::size_t>(t.y) * R + t.x) * 4 + c] = static_cast<float>(b[c]);
  }
  return map;
}

}  // namespace gonio::sim
