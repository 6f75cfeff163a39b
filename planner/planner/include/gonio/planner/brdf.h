#pragma once
// Reflectance models whose parameters the planner estimates.
//
// Directions are unit vectors in the local frame of a surface point (z = normal), both pointing
// away from the surface: wi towards the light, wo towards the camera.

#include <cmath>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace gonio::planner {

class BrdfModel {
 public:
  virtual ~BrdfModel() = default;

  virtual std::string name() const = 0;
  // L, the number of parameters in beta.
  virtual int parameter_count() const = 0;
  virtual std::vector<std::string> parameter_names() const = 0;

  virtual double value(const double* beta, const Eigen::Vector3d& wi, const Eigen::Vector3d& wo) const = 0;
  // Writes df/dbeta (parameter_count() entries) to grad and returns f.
  virtual double gradient(const double* beta, const Eigen::Vector3d& wi, const Eigen::Vector3d& wo,
                          double* grad) const = 0;

  // Empty when beta is a valid parameter vector, else what is wrong with it.
  virtual std::string check(std::span<const double> beta) const = 0;
};

// Isotropic one-lobe Lafortune model, beta = (rho_d, c_xy, c_z, N):
//   f = rho_d + max(0, c_xy (wi.x wo.x + wi.y wo.y) + c_z wi.z wo.z)^N.
// Gradient (Lensch et al. 2003, appendix A, without its spurious factor N in df/dN):
//   df/dc_xy = N base^(N-1) (wi.x wo.x + wi.y wo.y),  df/dc_z = N base^(N-1) wi.z wo.z,
//   df/dN = base^N ln(base); all three are 0 where base <= 0.
class LafortuneModel final : public BrdfModel {
 public:
  static constexpr int kParameters = 4;

  std::string name() const override { return "lafortune"; }
  int parameter_count() const override { return kParameters; }
  std::vector<std::string> parameter_names() const override;
  double value(const double* beta, const Eigen::Vector3d& wi, const Eigen::Vector3d& wo) const override;
  double gradient(const double* beta, const Eigen::Vector3d& wi, const Eigen::Vector3d& wo,
                  double* grad) const override;
  std::string check(std::span<const double> beta) const override;

  // gradient() from the lobe's two dot products, sxy = wi.x wo.x + wi.y wo.y and
  // sz = wi.z wo.z, inline for the evaluators' inner loops. An integral exponent (as the
  // defaults and most fits have) raises base by multiplication rather than by exp.
  static double lobe_gradient(const double* beta, double sxy, double sz, double* grad) {
    const double base = beta[1] * sxy + beta[2] * sz;
    grad[0] = 1.0;
    if (!(base > 0.0)) {
      grad[1] = grad[2] = grad[3] = 0.0;
      return beta[0];
    }
    const double N = beta[3];
    const double log_base = std::log(base);
    double lobe;  // base^N
    if (N <= 64.0 && N == static_cast<double>(static_cast<int>(N))) {
      lobe = 1.0;
      double p = base;
      for (unsigned n = static_cast<unsigned>(N); n; n >>= 1, p *= p)
        if (n & 1u) lobe *= p;
    } else {
      lobe = std::exp(N * log_base);
    }
    const double slope = N * lobe / base;  // N base^(N-1)
    grad[1] = slope * sxy;
    grad[2] = slope * sz;
    grad[3] = lobe * log_base;
    return beta[0] + lobe;
  }
};

// The parameters of the paper's one-pixel example (section 5).
inline constexpr double kPaperBeta[4] = {0.3, -0.8, 0.8, 10.0};

}  // namespace gonio::planner
