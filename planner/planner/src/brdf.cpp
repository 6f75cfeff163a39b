#include "gonio/planner/brdf.h"

#include <cmath>
#include <sstream>

namespace gonio::planner {

std::vector<std::string> LafortuneModel::parameter_names() const {
  return {"rho_d", "c_xy", "c_z", "N"};
}

double LafortuneModel::value(const double* beta, const Eigen::Vector3d& wi, const Eigen::Vector3d& wo) const {
  const double base = beta[1] * (wi.x() * wo.x() + wi.y() * wo.y()) + beta[2] * wi.z() * wo.z();
  return beta[0] + (base > 0.0 ? std::pow(base, beta[3]) : 0.0);
}

double LafortuneModel::gradient(const double* beta, const Eigen::Vector3d& wi, const Eigen::Vector3d& wo,
                                double* grad) const {
  return lobe_gradient(beta, wi.x() * wo.x() + wi.y() * wo.y(), wi.z() * wo.z(), grad);
}

std::string LafortuneModel::check(std::span<const double> beta) const {
  std::ostringstream why;
  if (beta.size() != kParameters) {
    why << "the Lafortune model takes 4 parameters (rho_d,c_xy,c_z,N), got " << beta.size();
    return why.str();
  }
  for (double b : beta) {
    if (!std::isfinite(b)) return "Lafortune parameters must be finite numbers";
  }
  if (beta[0] < 0.0) return "rho_d must be >= 0";
  if (beta[3] < 1.0) return "the lobe exponent N must be >= 1";
  return {};
}

}  // namespace gonio::planner
