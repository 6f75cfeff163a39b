#include "gonio/sim/materials.h"

#include <cmath>
#include <random>
#include <sstream>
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

namespace {
std::shared_ptr<const Brdf> bundled(const std::string& name) {
  for (const auto& m : bundled_materials())
    if (m.name == name) return LafortuneBrdf::one_lobe(m.beta[0], m.beta[1], m.beta[2], m.beta[3]);
  return nullptr;
}

// Uniform in [lo, hi) from the generator's raw bits (the same on every platform, unlike
// std::uniform_real_distribution).
double uniform_in(std::mt19937_64& rng, double lo, double hi) {
  return lo + (hi - lo) * static_cast<double>(rng() >> 11) * 0x1.0p-53;
}

Eigen::Vector3d random_direction(std::mt19937_64& rng) {
  Eigen::Vector3d c;
  do c = {uniform_in(rng, -1, 1), uniform_in(rng, -1, 1), uniform_in(rng, -1, 1)};
  while (c.squaredNorm() > 1.0 || c.squaredNorm() < 1e-4);
  return c.normalized();
}
}  // namespace

SceneMaterial SceneMaterial::uniform(std::shared_ptr<const Brdf> brdf, std::string description) {
  SceneMaterial m;
  m.brdfs_ = {std::move(brdf)};
  m.description_ = std::move(description);
  return m;
}

SceneMaterial SceneMaterial::mixed(std::shared_ptr<const Brdf> above, std::shared_ptr<const Brdf> below,
                                   std::string description) {
  SceneMaterial m;
  m.brdfs_ = {std::move(above), std::move(below)};
  m.description_ = std::move(description);
  return m;
}

SceneMaterial SceneMaterial::patches(std::vector<std::shared_ptr<const Brdf>> brdfs, std::uint64_t seed,
                                     std::string description) {
  if (brdfs.empty()) throw std::invalid_argument("patches need one material at least");
  SceneMaterial m;
  std::mt19937_64 rng(seed);
  for (std::size_t k = 0; k < brdfs.size(); ++k) m.centres_.push_back(random_direction(rng));
  m.brdfs_ = std::move(brdfs);
  m.description_ = std::move(description);
  return m;
}

SceneMaterial SceneMaterial::named(const std::string& name, std::uint64_t seed) {
  if (auto b = bundled(name)) return uniform(b, name);
  if (name == "mixed") return mixed(bundled("paint"), bundled("clay"), name);
  if (name == "patches") {
    // Distinct materials: diffuse from dark to bright, lobes from broad to sharp, each patch's
    // centre a random direction; the lobe by its peak (c^N at the mirror direction, 0.1 to 2) and
    // sharpness, so every patch's highlight shows.
    std::mt19937_64 rng(seed);
    SceneMaterial m;
    for (int k = 0; k < kPatches; ++k) {
      m.centres_.push_back(random_direction(rng));
      const double rho = uniform_in(rng, 0.05, 0.6), n = uniform_in(rng, 3.0, 80.0), peak = uniform_in(rng, 0.1, 2.0);
      const double lobe = std::pow(peak, 1.0 / n);
      m.brdfs_.push_back(LafortuneBrdf::one_lobe(rho, -lobe, lobe, n));
    }
    m.description_ = name;
    return m;
  }
  throw std::invalid_argument("no material '" + name + "' (clay, paint, metal, mixed, patches, or four numbers)");
}

void surface_frame(const Eigen::Vector3d& n, Eigen::Vector3d& t, Eigen::Vector3d& b) {
  t = Eigen::Vector3d::UnitZ().cross(n);
  if (t.squaredNorm() < 1e-12) t = n.cross(Eigen::Vector3d::UnitX()).cross(n);
  t.normalize();
  b = n.cross(t);
}

std::shared_ptr<const LafortuneBrdf> one_lobe_material(const std::vector<double>& v) {
  if (v.size() != 4) throw std::invalid_argument("a material takes rho_d, c_xy, c_z, N");
  auto refuse = [](const std::string& what, double x, const std::string& rule) {
    std::ostringstream s;
    s << what << " " << x << " " << rule;
    throw std::invalid_argument(s.str());
  };
  if (!(v[0] >= 0 && v[0] <= 1)) refuse("rho_d", v[0], "must lie in [0, 1]");
  if (!std::isfinite(v[1])) refuse("c_xy", v[1], "must be a number");
  if (!(v[2] >= 0) || !std::isfinite(v[2])) refuse("c_z", v[2], "must not be negative");
  if (!(v[3] > 0) || v[3] > 10000) refuse("N", v[3], "must lie in (0, 10000]");
  return LafortuneBrdf::one_lobe(v[0], v[1], v[2], v[3]);
}

SceneMaterial SceneMaterial::numbers(const std::vector<double>& v) {
  auto brdf = one_lobe_material(v);
  std::ostringstream d;
  d << "[" << v[0] << ", " << v[1] << ", " << v[2] << ", " << v[3] << "]";
  return uniform(std::move(brdf), d.str());
}

const Brdf& SceneMaterial::at(const Eigen::Vector3d& p) const {
  if (!centres_.empty()) {
    std::size_t best = 0;
    for (std::size_t k = 1; k < centres_.size(); ++k)
      if (centres_[k].dot(p) > centres_[best].dot(p)) best = k;
    return *brdfs_[best];
  }
  if (brdfs_.size() == 2) return *brdfs_[p.z() >= 0 ? 0 : 1];
  return *brdfs_[0];
}

bool SceneMaterial::coloured() const {
  for (const auto& b : brdfs_)
    if (b->coloured()) return true;
  return false;
}

std::vector<float> parameter_map(const geometry::SurfaceAtlas& atlas, const SceneMaterial& material) {
  const int R = atlas.resolution;
  std::vector<float> map(static_cast<std::size_t>(R) * R * 4, 0.0f);
  for (const auto& t : atlas.texels) {
    const auto b = material.at(t.position).one_lobe();
    if (!b)
      throw std::invalid_argument("the material '" + material.description() +
                                  "' is not the fit's one-lobe model everywhere: it has no parameter map");
    for (int c = 0; c < 4; ++c) map[(static_cast<std::size_t>(t.y) * R + t.x) * 4 + c] = static_cast<float>((*b)[c]);
  }
  return map;
}

}  // namespace gonio::sim
