#pragma once
// Derivative-free local minimisers for refining a discrete view (section 5.1).

#include <cstddef>
#include <functional>
#include <random>

#include <Eigen/Core>

namespace gonio::geometry {

using Objective4 = std::function<double(const Eigen::VectorXd&)>;

struct MinimiseResult {
  Eigen::VectorXd x;
  double value = 0.0;
  std::size_t evaluations = 0;
};

// Nelder-Mead simplex, started from x0 plus random points within +-step of it (as the paper
// does), for at most `budget` evaluations.
MinimiseResult minimise_nelder_mead(const Objective4& f, const Eigen::VectorXd& x0, double step, std::size_t budget,
                                    std::mt19937_64& rng);

// Powell's method with golden-section line searches over +-step, for at most `budget`
// evaluations.
MinimiseResult minimise_powell(const Objective4& f, const Eigen::VectorXd& x0, double step, std::size_t budget);

}  // namespace gonio::geometry
