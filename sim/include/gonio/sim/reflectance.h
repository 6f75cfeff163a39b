#pragma once
// Ground-truth BRDFs of the simulator, evaluated exactly, per channel, in a surface's local frame
// (z the normal, x the tangent). They are the truths the fit is tested against, so none is
// restricted to the fit's model: the general Lafortune form (up to three lobes, each anisotropic
// and per channel), microfacet GGX with Smith masking and Fresnel over a Lambertian or Oren-Nayar
// base, and measured isotropic tables in MERL's format (merl.h).

#include <array>
#include <memory>
#include <optional>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>

namespace gonio::sim {

using Rgb = std::array<double, 3>;

class Brdf {
 public:
  virtual ~Brdf() = default;
  // f(wi, wo) per channel (1/sr): wi towards the light, wo towards the camera, both unit vectors
  // in the local frame; 0 where either lies below the surface.
  virtual Rgb value(const Eigen::Vector3d& wi, const Eigen::Vector3d& wo) const = 0;
  // Whether the channels differ anywhere (a colour camera tells them apart).
  virtual bool coloured() const = 0;
  // (rho_d, c_xy, c_z, N) where this BRDF is exactly the fit's own model, one grey isotropic
  // Lafortune lobe: the form a parameter map can hold.
  virtual std::optional<std::array<double, 4>> one_lobe() const { return std::nullopt; }
  // The constant part of f per channel (1/sr), where the model has one: what a fit's rho_d is
  // compared with.
  virtual std::optional<Rgb> diffuse_term() const { return std::nullopt; }
};

// One lobe of the general Lafortune model, per channel c:
//   (cx_c wi.x wo.x + cy_c wi.y wo.y + cz_c wi.z wo.z)^n_c, 0 where the base is <= 0.
struct LafortuneLobe {
  Rgb cx{}, cy{}, cz{}, n{1, 1, 1};
};

// f_c = diffuse_c + the sum of the lobes. `diffuse` is the constant term of f (1/sr): an albedo
// a gives a / pi.
class LafortuneBrdf final : public Brdf {
 public:
  static constexpr std::size_t kMaxLobes = 3;
  // Throws std::invalid_argument naming what is wrong: more than three lobes, a diffuse term
  // outside [0, 1], c_z < 0, an exponent outside (0, 10000], a value that is not finite.
  LafortuneBrdf(Rgb diffuse, std::vector<LafortuneLobe> lobes);
  // The fit's own model: one grey isotropic lobe.
  static std::shared_ptr<const LafortuneBrdf> one_lobe(double rho_d, double c_xy, double c_z, double n);

  Rgb value(const Eigen::Vector3d& wi, const Eigen::Vector3d& wo) const override;
  bool coloured() const override;
  std::optional<std::array<double, 4>> one_lobe() const override;
  std::optional<Rgb> diffuse_term() const override { return diffuse_; }
  const Rgb& diffuse() const { return diffuse_; }
  const std::vector<LafortuneLobe>& lobes() const { return lobes_; }

 private:
  Rgb diffuse_;
  std::vector<LafortuneLobe> lobes_;
};

// A microfacet BRDF: GGX (Trowbridge-Reitz) normals of roughness alpha_x, alpha_y (along the
// tangent and the bitangent; alpha = roughness, not its square), height-correlated Smith masking,
// exact unpolarised Fresnel, over a diffuse base:
//   f = base + D(h) G2(wi, wo) F(wi.h) / (4 wi.z wo.z).
// The layers are summed, not energy-coupled: this is a truth to fit, not a physical coating.
struct Microfacet {
  enum class Base { lambert, oren_nayar };
  double alpha_x = 0.1, alpha_y = 0.1;
  // Fresnel of a dielectric of refractive index `ior`, or of a conductor of complex index
  // eta + i k per channel.
  bool conductor = false;
  double ior = 1.5;
  Rgb eta{}, k{};
  Base base = Base::lambert;
  Rgb albedo{};        // the base's, per channel (Lambert: f = albedo / pi)
  double sigma = 0.0;  // Oren-Nayar's facet slope deviation, radians
};

inline constexpr std::pair<Microfacet::Base, std::string_view> kMicrofacetBaseNames[] = {
    {Microfacet::Base::lambert, "lambert"}, {Microfacet::Base::oren_nayar, "oren-nayar"}};
constexpr const auto& enum_names(Microfacet::Base) {
  return kMicrofacetBaseNames;
}

class MicrofacetBrdf final : public Brdf {
 public:
  // Throws std::invalid_argument: a roughness outside [0.01, 1], an ior outside (1, 10], a
  // conductor's eta not positive or k negative, an albedo outside [0, 1], sigma outside [0, pi/2].
  explicit MicrofacetBrdf(const Microfacet& m);
  Rgb value(const Eigen::Vector3d& wi, const Eigen::Vector3d& wo) const override;
  bool coloured() const override;
  // Lambert's albedo / pi (Oren-Nayar's base varies with the directions: none).
  std::optional<Rgb> diffuse_term() const override;
  const Microfacet& parameters() const { return m_; }

 private:
  Microfacet m_;
};

// Fresnel reflectance of unpolarised light arriving at cos_theta from outside a medium of
// complex refractive index eta + i k (k = 0: a dielectric).
double fresnel(double cos_theta, double eta, double k);

}  // namespace gonio::sim
