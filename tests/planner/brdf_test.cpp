#include "gonio/planner/brdf.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace gonio::planner {
namespace {

Eigen::Vector3d random_hemisphere(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Vector3d d;
  do {
    d = {n(rng), n(rng), n(rng)};
  } while (d.norm() < 1e-6);
  d.normalize();
  d.z() = std::abs(d.z());
  return d;
}

TEST(Lafortune, GradientMatchesCentralDifferences) {
  LafortuneModel model;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int checked = 0;
  for (int trial = 0; trial < 4000; ++trial) {
    const double beta[4] = {u(rng), -1.2 * u(rng), 0.3 + 0.9 * u(rng), 1.0 + 40.0 * u(rng)};
    const Eigen::Vector3d wi = random_hemisphere(rng), wo = random_hemisphere(rng);
    const double base = beta[1] * (wi.x() * wo.x() + wi.y() * wo.y()) + beta[2] * wi.z() * wo.z();
    if (base < 1e-3) continue;  // Away from the lobe's kink at base = 0.
    double grad[4];
    const double f = model.gradient(beta, wi, wo, grad);
    EXPECT_NEAR(f, model.value(beta, wi, wo), 1e-14 * std::max(1.0, f));
    for (int p = 0; p < 4; ++p) {
      double plus[4], minus[4];
      std::copy(beta, beta + 4, plus);
      std::copy(beta, beta + 4, minus);
      const double h = 1e-6 * std::max(1.0, std::abs(beta[p]));
      plus[p] += h;
      minus[p] -= h;
      const double fd = (model.value(plus, wi, wo) - model.value(minus, wi, wo)) / (2 * h);
      EXPECT_NEAR(grad[p], fd, 1e-6 * std::max(1.0, std::abs(fd))) << "parameter " << p << " at trial " << trial;
    }
    ++checked;
  }
  EXPECT_GT(checked, 1000);
}

TEST(Lafortune, ExponentDerivativeHasNoFactorN) {
  // Light and camera along the normal: base = c_z, so f = rho_d + c_z^N and
  // df/dN = c_z^N ln(c_z) (the appendix's extra factor N would make it 10x larger here).
  LafortuneModel model;
  const double beta[4] = {0.3, -0.8, 0.8, 10.0};
  const Eigen::Vector3d z(0, 0, 1);
  double grad[4];
  model.gradient(beta, z, z, grad);
  EXPECT_NEAR(grad[3], std::pow(0.8, 10.0) * std::log(0.8), 1e-15);
  EXPECT_NEAR(grad[2], 10.0 * std::pow(0.8, 9.0), 1e-14);
  EXPECT_DOUBLE_EQ(grad[1], 0.0);
  EXPECT_DOUBLE_EQ(grad[0], 1.0);
}

TEST(Lafortune, LobeIsClampedAtZero) {
  LafortuneModel model;
  const double beta[4] = {0.25, 0.8, -0.8, 5.0};  // base < 0 for these directions
  const Eigen::Vector3d wi = Eigen::Vector3d(0.3, 0.1, 0.9).normalized();
  const Eigen::Vector3d wo = Eigen::Vector3d(-0.2, 0.4, 0.8).normalized();
  double grad[4];
  EXPECT_DOUBLE_EQ(model.gradient(beta, wi, wo, grad), 0.25);
  EXPECT_DOUBLE_EQ(grad[0], 1.0);
  EXPECT_DOUBLE_EQ(grad[1], 0.0);
  EXPECT_DOUBLE_EQ(grad[2], 0.0);
  EXPECT_DOUBLE_EQ(grad[3], 0.0);
}

TEST(Lafortune, IsReciprocal) {
  LafortuneModel model;
  std::mt19937_64 rng(11);
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector3d a = random_hemisphere(rng), b = random_hemisphere(rng);
    EXPECT_DOUBLE_EQ(model.value(kPaperBeta, a, b), model.value(kPaperBeta, b, a));
  }
}

TEST(Lafortune, CheckNamesTheBadParameter) {
  LafortuneModel model;
  EXPECT_EQ(model.check(std::vector<double>{0.3, -0.8, 0.8, 10}), "");
  EXPECT_NE(model.check(std::vector<double>{0.3, -0.8, 0.8}).find("4 parameters"), std::string::npos);
  EXPECT_NE(model.check(std::vector<double>{NAN, -0.8, 0.8, 10}).find("finite"), std::string::npos);
  EXPECT_NE(model.check(std::vector<double>{-0.1, -0.8, 0.8, 10}).find("rho_d"), std::string::npos);
  EXPECT_NE(model.check(std::vector<double>{0.3, -0.8, 0.8, 0.5}).find("exponent N"), std::string::npos);
}

}  // namespace
}  // namespace gonio::planner
