#include "gonio/planner/uncertainty.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Eigenvalues>

#include "gonio/planner/brdf.h"
#include "gonio/planner/symmetric_eigen.h"

namespace gonio::planner {
namespace {

using Mat = std::vector<double>;  // 4x4 row-major

Eigen::Vector3d random_direction_above(std::mt19937_64& rng, double min_z) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Vector3d d;
  do {
    d = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
    d.z() = std::abs(d.z());
  } while (d.z() < min_z);
  return d;
}

// An H as a scan produces it: a sum of weighted outer products of Lafortune gradients.
Mat scan_hessian(std::mt19937_64& rng, int samples, std::vector<std::array<double, 4>>* gs = nullptr) {
  LafortuneModel model;
  Mat H(16, 0.0);
  for (int s = 0; s < samples; ++s) {
    const Eigen::Vector3d wi = random_direction_above(rng, 0.2);
    // Bias towards the mirror direction so that highlights are sampled.
    Eigen::Vector3d wo = Eigen::Vector3d(-wi.x(), -wi.y(), wi.z()) + 0.3 * random_direction_above(rng, 0.0);
    wo.normalize();
    if (wo.z() < 0.2) continue;
    std::array<double, 4> g{};
    model.gradient(kPaperBeta, wi, wo, g.data());
    const double w = wi.z() * wo.z();
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) H[r * 4 + c] += w * g[r] * g[c];
    if (gs) gs->push_back(g);
  }
  return H;
}

// A graded H = D A D: A well conditioned, D spanning eight orders, eigenvalues ~1e-9 ... 1e7.
Mat graded_hessian(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::Matrix4d B;
  for (int i = 0; i < 16; ++i) B(i / 4, i % 4) = u(rng);
  Eigen::Matrix4d A = B * B.transpose() + 0.5 * Eigen::Matrix4d::Identity();
  const double d[4] = {std::pow(10.0, 3.3), std::pow(10.0, 1.2), std::pow(10.0, -1.7), std::pow(10.0, -4.6)};
  Mat H(16);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) H[r * 4 + c] = d[r] * A(r, c) * d[c];
  return H;
}

std::array<long double, 4> reference_eigenvalues(const Mat& H) {
  long double a[16], lambda[4], v[16], work[16];
  for (int i = 0; i < 16; ++i) a[i] = H[i];
  symmetric_eigen(a, 4, lambda, v, work);
  return {lambda[0], lambda[1], lambda[2], lambda[3]};
}

double max_relative_error(const double* lambda, const std::array<long double, 4>& ref) {
  double worst = 0.0;
  for (int i = 0; i < 4; ++i) worst = std::max(worst, static_cast<double>(std::abs((lambda[i] - ref[i]) / ref[i])));
  return worst;
}

TEST(SymmetricEigen, KeepsSmallEigenvaluesOfGradedMatricesAccurate) {
  std::mt19937_64 rng(3);
  double worst_jacobi = 0.0, worst_float = 0.0, spread = 0.0;
  for (int trial = 0; trial < 300; ++trial) {
    const Mat H = graded_hessian(rng);
    const auto ref = reference_eigenvalues(H);
    spread = std::max(spread, static_cast<double>(ref[3] / ref[0]));
    double lambda[4], v[16], work[16];
    symmetric_eigen(H.data(), 4, lambda, v, work);
    worst_jacobi = std::max(worst_jacobi, max_relative_error(lambda, ref));

    Eigen::Matrix4f Hf;
    for (int i = 0; i < 16; ++i) Hf(i / 4, i % 4) = static_cast<float>(H[i]);
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix4f> es(Hf);
    double lf[4];
    for (int i = 0; i < 4; ++i) lf[i] = es.eigenvalues()(i);
    worst_float = std::max(worst_float, max_relative_error(lf, ref));
  }
  EXPECT_GT(spread, 1e12);         // the matrices are as graded as claimed
  EXPECT_LT(worst_jacobi, 1e-12);  // double Jacobi: every eigenvalue to ~machine precision
  EXPECT_GT(worst_float, 1e-2);    // a float tridiagonal-QR solve loses the small ones
}

TEST(SymmetricEigen, ReconstructsScanHessians) {
  std::mt19937_64 rng(5);
  for (int trial = 0; trial < 200; ++trial) {
    const Mat H = scan_hessian(rng, 3 + trial % 40);
    double lambda[4], v[16], work[16];
    symmetric_eigen(H.data(), 4, lambda, v, work);
    const auto ref = reference_eigenvalues(H);
    for (int i = 0; i < 4; ++i) {
      if (ref[i] > 1e-9) {
        EXPECT_NEAR(lambda[i] / ref[i], 1.0, 1e-8) << trial;
      }
    }
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) {
        double s = 0.0;
        for (int j = 0; j < 4; ++j) s += v[r * 4 + j] * lambda[j] * v[c * 4 + j];
        EXPECT_NEAR(s, H[r * 4 + c], 1e-12 * std::abs(ref[3]));
      }
  }
}

// A rotation about a fixed axis applied to diag(values).
Mat rotated_diagonal(const double values[4]) {
  Eigen::Matrix4d Q = Eigen::Matrix4d::Identity();
  const double a = 0.7, b = -1.1;
  Eigen::Matrix4d R1 = Eigen::Matrix4d::Identity(), R2 = Eigen::Matrix4d::Identity();
  R1(0, 0) = R1(1, 1) = std::cos(a);
  R1(0, 1) = -std::sin(a);
  R1(1, 0) = std::sin(a);
  R2(1, 1) = R2(3, 3) = std::cos(b);
  R2(1, 3) = -std::sin(b);
  R2(3, 1) = std::sin(b);
  Q = R1 * R2;
  Eigen::Matrix4d D = Eigen::Vector4d(values[0], values[1], values[2], values[3]).asDiagonal();
  Eigen::Matrix4d H = Q * D * Q.transpose();
  Mat out(16);
  for (int i = 0; i < 16; ++i) out[i] = H(i / 4, i % 4);
  return out;
}

TEST(Uncertainty, PseudoInverseNormsMatchClosedForms) {
  UncertaintyOptions two, frob;
  frob.norm = CovarianceNorm::frobenius;
  const double values[4] = {4.0, 0.0, 2.0, 0.0};
  const Mat H = rotated_diagonal(values);
  double lambda[4], v[16], work[16];
  symmetric_eigen(H.data(), 4, lambda, v, work);
  EXPECT_EQ(rank_of(lambda, 4, two), 2);
  EXPECT_NEAR(pseudo_inverse_norm(lambda, 4, two), 0.5, 1e-14);
  EXPECT_NEAR(pseudo_inverse_norm(lambda, 4, frob), std::sqrt(0.25 + 0.0625), 1e-14);

  const double full[4] = {8.0, 0.5, 2.0, 1e-6};
  const Mat F = rotated_diagonal(full);
  symmetric_eigen(F.data(), 4, lambda, v, work);
  EXPECT_EQ(rank_of(lambda, 4, two), 4);
  EXPECT_NEAR(pseudo_inverse_norm(lambda, 4, two) / 1e6, 1.0, 1e-9);
  EXPECT_NEAR(pseudo_inverse_norm(lambda, 4, frob), std::sqrt(1.0 / 64 + 4.0 + 0.25 + 1e12), 1e-3);
}

TEST(Uncertainty, RankCutAndContinuationLevels) {
  UncertaintyOptions o;  // Inf = 1e9, exponential
  const double below[4] = {1e-10, 1e-9, 2e-9, 1.0};
  EXPECT_EQ(rank_of(below, 4, o), 2);  // 1e-9 itself is not above 1/Inf
  const double zero[4] = {0, 0, 0, 0};
  EXPECT_DOUBLE_EQ(rank_continued_uncertainty(zero, 4, o), 1111e9);
  const double rank1[4] = {0, 0, 0, 4.0};
  EXPECT_DOUBLE_EQ(rank_continued_uncertainty(rank1, 4, o), 111e9 + 1000 * 0.25);
  const double rank4[4] = {0.5, 1, 2, 4};
  EXPECT_DOUBLE_EQ(rank_continued_uncertainty(rank4, 4, o), 2.0);
  o.continuation = RankContinuation::linear;
  EXPECT_DOUBLE_EQ(rank_continued_uncertainty(rank1, 4, o), 3e9 + 0.25);
  EXPECT_DOUBLE_EQ(rank_continued_uncertainty(zero, 4, o), 4e9);
}

// Gain by brute force: U before minus U after, each from a fresh long-double solve. The
// planner treats eigenvalues at or below the rank cut as zero, so the reference does too.
double reference_gain(const Mat& H, const std::array<double, 4>& g, double w, const UncertaintyOptions& o,
                      int* rank_after) {
  long double a[16], b[16], la[4], lb[4], v[16], work[16];
  for (int i = 0; i < 16; ++i) a[i] = H[i];
  symmetric_eigen(a, 4, la, v, work);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) {
      long double s = static_cast<long double>(w) * g[r] * g[c];
      for (int j = 0; j < 4; ++j)
        if (la[j] > 1.0L / o.inf) s += v[r * 4 + j] * la[j] * v[c * 4 + j];
      b[r * 4 + c] = s;
    }
  symmetric_eigen(b, 4, lb, v, work);
  double da[4], db[4];
  for (int i = 0; i < 4; ++i) {
    da[i] = static_cast<double>(la[i]);
    db[i] = static_cast<double>(lb[i]);
  }
  *rank_after = rank_of(db, 4, o);
  const int ka = rank_of(da, 4, o), kb = *rank_after;
  if (ka == kb) {
    // Same rank: difference of the norms, in long double to avoid the cancellation.
    auto norm = [&](const long double* l, int k) {
      long double s = 0;
      if (k == 0) return s;
      if (o.norm == CovarianceNorm::two) return 1.0L / l[4 - k];
      for (int i = 4 - k; i < 4; ++i) s += 1.0L / (l[i] * l[i]);
      return std::sqrt(s);
    };
    return static_cast<double>(continuation_scale(ka, 4, o) * (norm(la, ka) - norm(lb, kb)));
  }
  return rank_continued_uncertainty(da, 4, o) - rank_continued_uncertainty(db, 4, o);
}

class GainKernel : public ::testing::TestWithParam<std::tuple<CovarianceNorm, RankContinuation>> {};

TEST_P(GainKernel, MatchesFreshSolveAtEveryRank) {
  UncertaintyOptions o;
  o.norm = std::get<0>(GetParam());
  o.continuation = std::get<1>(GetParam());
  std::mt19937_64 rng(17);
  int checked_per_rank[5] = {};
  for (int trial = 0; trial < 3000; ++trial) {
    const int samples = trial % 7;  // ranks 0 ... 4 and beyond
    std::vector<std::array<double, 4>> gs;
    UncertaintyField field(1, 4, o);
    scan_hessian(rng, samples, &gs);
    LafortuneModel model;
    for (const auto& g : gs) field.add_sample(0, g.data(), 1.0);
    Mat H(16);
    field.hessian(0, H.data());
    const Eigen::Vector3d wi = random_direction_above(rng, 0.2);
    const Eigen::Vector3d wo = random_direction_above(rng, 0.2);
    std::array<double, 4> g{};
    model.gradient(kPaperBeta, wi, wo, g.data());
    const double w = wi.z() * wo.z();
    int rank_after = 0;
    const double ref = reference_gain(H, g, w, o, &rank_after);
    const double got = field.gain(0, g.data(), w);
    EXPECT_GE(got, 0.0);
    EXPECT_NEAR(got, ref, 1e-6 * std::abs(ref) + 1e-300)
        << "trial " << trial << " rank " << field.rank(0) << "->" << rank_after;
    ++checked_per_rank[field.rank(0)];

    // The cached state agrees with its own gain: U drops by exactly what gain() predicted.
    const double before = field.uncertainty(0);
    field.add_sample(0, g.data(), w);
    EXPECT_NEAR(before - field.uncertainty(0), got, 1e-6 * std::abs(got) + 1e-12 * before);
  }
  for (int k = 0; k <= 4; ++k) EXPECT_GT(checked_per_rank[k], 100) << "rank " << k;
}

INSTANTIATE_TEST_SUITE_P(NormsAndContinuations, GainKernel,
                         ::testing::Combine(::testing::Values(CovarianceNorm::two, CovarianceNorm::frobenius),
                                            ::testing::Values(RankContinuation::exponential,
                                                              RankContinuation::linear)));

// The smallest eigenvalue above the rank cut (infinity when there is none).
double smallest_counted_eigenvalue(const UncertaintyField& f) {
  const double* l = f.eigenvalues(0);
  for (int i = 0; i < 4; ++i)
    if (l[i] > 1.0 / f.options().inf) return l[i];
  return INFINITY;
}

TEST(Uncertainty, AnyRankGainBeatsAnyShrinkage) {
  LafortuneModel model;
  for (auto norm : {CovarianceNorm::two, CovarianceNorm::frobenius}) {
    UncertaintyOptions o;
    o.norm = norm;
    std::mt19937_64 rng(23);
    // Across points, wherever covariances are far from Inf (eigenvalues >= 1e-5): the smallest
    // gain that raises a rank exceeds the largest gain that does not.
    double min_rank_gain = INFINITY, max_shrink = 0.0;
    int raised = 0, shrunk = 0, same_point_pairs = 0;
    for (int trial = 0; trial < 2000; ++trial) {
      UncertaintyField field(1, 4, o);
      std::vector<std::array<double, 4>> gs;
      scan_hessian(rng, trial % 8, &gs);
      for (const auto& g : gs) field.add_sample(0, g.data(), 1.0);
      const int k = field.rank(0);
      // For one point, always: every rank-raising sample beats every other sample.
      double point_min_raise = INFINITY, point_max_other = 0.0;
      for (int s = 0; s < 20; ++s) {
        const Eigen::Vector3d wi = random_direction_above(rng, 0.2);
        const Eigen::Vector3d wo = random_direction_above(rng, 0.2);
        std::array<double, 4> g{};
        model.gradient(kPaperBeta, wi, wo, g.data());
        const double w = wi.z() * wo.z();
        const double gain = field.gain(0, g.data(), w);
        UncertaintyField after = field;
        after.add_sample(0, g.data(), w);
        const bool realistic = smallest_counted_eigenvalue(field) >= 1e-5 && smallest_counted_eigenvalue(after) >= 1e-5;
        if (after.rank(0) > k) {
          point_min_raise = std::min(point_min_raise, gain);
          if (realistic) {
            min_rank_gain = std::min(min_rank_gain, gain);
            ++raised;
          }
        } else {
          point_max_other = std::max(point_max_other, gain);
          if (realistic) {
            max_shrink = std::max(max_shrink, gain);
            ++shrunk;
          }
        }
      }
      if (std::isfinite(point_min_raise) && point_max_other > 0.0) {
        EXPECT_GT(point_min_raise, point_max_other) << "trial " << trial;
        ++same_point_pairs;
      }
    }
    EXPECT_GT(same_point_pairs, 100);
    EXPECT_GT(raised, 500);
    EXPECT_GT(shrunk, 200);
    EXPECT_GT(min_rank_gain, max_shrink);
  }
}

TEST(Uncertainty, ZeroWeightChangesNothing) {
  UncertaintyField field(2, 4, {});
  const double g[4] = {1, 0.5, 0.25, 0.1};
  EXPECT_EQ(field.gain(0, g, 0.0), 0.0);
  field.add_sample(0, g, 0.0);
  EXPECT_EQ(field.rank(0), 0);
  EXPECT_EQ(field.samples(0), 0);
  field.add_sample(1, g, 0.5);
  EXPECT_EQ(field.rank(1), 1);
  double sv[4];
  field.covariance_singular_values(1, sv);
  EXPECT_EQ(sv[0], 0.0);
  EXPECT_NEAR(sv[3], 1.0 / (0.5 * (1 + 0.25 + 0.0625 + 0.01)), 1e-12);
}

}  // namespace
}  // namespace gonio::planner
