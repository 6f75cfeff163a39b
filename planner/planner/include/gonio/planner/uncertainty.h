#pragma once
#include <string_view>
// Per-point parameter uncertainty (Lensch et al. 2003, sections 4-6).
//
// Every surface point accumulates the Gauss-Newton Hessian H = sum of w g g^T over its samples,
// g = df/dbeta at the current estimate, w = cos(theta_i) cos(theta_o). Its uncertainty is a norm
// of the covariance CoV = H^+ (pseudo-inverse), continued below full rank so that any rank gain
// outweighs any shrinkage (section 5).

#include <cstddef>
#include <numbers>
#include <string>
#include <vector>

#include "gonio/base/names.h"

namespace gonio::planner {

enum class CovarianceNorm { two, frobenius };
inline constexpr std::pair<CovarianceNorm, std::string_view> kCovarianceNormNames[] = {
    {CovarianceNorm::two, "2"}, {CovarianceNorm::frobenius, "frob"}};
constexpr const auto& enum_names(CovarianceNorm) {
  return kCovarianceNormNames;
}

// How the uncertainty continues while rank k < L (Inf = options.inf):
//   exponential (default): U = Inf * sum_{j=k+1..L} 10^(L-j) + 10^(L-k) ||H^+||
//   linear:                U = Inf * (L-k) + ||H^+||
// A view that raises the rank from k-1 to k then gains about 10^(L-k) (Inf - ||H^+||), resp.
// Inf - ||H^+||: the paper's F(k <= L).
enum class RankContinuation { exponential, linear };
inline constexpr std::pair<RankContinuation, std::string_view> kRankContinuationNames[] = {
    {RankContinuation::exponential, "exponential"}, {RankContinuation::linear, "linear"}};
constexpr const auto& enum_names(RankContinuation) {
  return kRankContinuationNames;
}

struct UncertaintyOptions {
  // Eigenvalues of H at or below 1/inf do not count towards its rank and are cut from H^+.
  double inf = 1e9;
  CovarianceNorm norm = CovarianceNorm::two;
  RankContinuation continuation = RankContinuation::exponential;
  // A sample whose light or view direction is further than this from the normal weighs 0.
  double max_angle = 80.0 * std::numbers::pi / 180.0;
  // Add 2 w g g^T, the Gauss-Newton Hessian of Q = sum (R - f)^2, instead of w g g^T: every
  // covariance halves.
  bool factor_two = false;

  // Empty when valid, else what is wrong.
  std::string validate() const;
};

// The chosen norm of the pseudo-inverse of a matrix with eigenvalues lambda[L] (ascending),
// counting only eigenvalues above the rank cut.
double pseudo_inverse_norm(const double* lambda, int L, const UncertaintyOptions& options);
// Number of eigenvalues above the rank cut.
int rank_of(const double* lambda, int L, const UncertaintyOptions& options);
// The continuation's terms for rank k: U = level + scale * ||H^+||.
double continuation_level(int k, int L, const UncertaintyOptions& options);
double continuation_scale(int k, int L, const UncertaintyOptions& options);
// The rank-continued uncertainty of a matrix with these (ascending) eigenvalues.
double rank_continued_uncertainty(const double* lambda, int L, const UncertaintyOptions& options);
// The same for a symmetric L x L matrix (row-major), by a fresh double-precision eigen-solve.
double rank_continued_uncertainty_of(const double* H, int L, const UncertaintyOptions& options);

// The accumulated H of many points, each kept as its eigen-decomposition H = V diag(lambda) V^T,
// so that the uncertainty gain of one more sample costs a rank-one (secular / Sherman-Morrison)
// update rather than a fresh solve, and planning cost does not grow with the views taken.
// Eigenvalues at or below the rank cut are numerically zero and are stored as 0: a sample then
// gains exactly what gain() predicted for it.
class UncertaintyField {
 public:
  UncertaintyField(std::size_t points, int parameters, const UncertaintyOptions& options);

  std::size_t size() const { return points_; }
  int parameters() const { return L_; }
  const UncertaintyOptions& options() const { return options_; }

  // Uncertainty U(H) - U(H + w g g^T) of point i, g with parameters() entries, w >= 0.
  double gain(std::size_t i, const double* g, double w) const;
  // Asks the CPU to bring point i's state into cache (for gain() soon after).
  void prefetch(std::size_t i) const {
    const char* p = reinterpret_cast<const char*>(state(i));
    for (std::size_t b = 0; b < stride_ * sizeof(double); b += 64) __builtin_prefetch(p + b);
    __builtin_prefetch(p + stride_ * sizeof(double) - 1);
  }
  // H += w g g^T (a sample with weight 0 is ignored). The update is solved in the eigenbasis,
  // diag(lambda) + w z z^T with z = V^T g, which keeps the small eigenvalues accurate.
  void add_sample(std::size_t i, const double* g, double w);

  double uncertainty(std::size_t i) const { return state(i)[kU]; }
  int rank(std::size_t i) const { return static_cast<int>(state(i)[kRank]); }
  int samples(std::size_t i) const { return static_cast<int>(state(i)[kSamples]); }
  // Writes H (L x L, row-major) to out.
  void hessian(std::size_t i, double* out) const;
  const double* eigenvalues(std::size_t i) const { return state(i) + lambda_offset(); }
  // Singular values of CoV = H^+, ascending, 0 for the missing ranks (parameters() entries).
  void covariance_singular_values(std::size_t i, double* out) const;
  double covariance_norm(std::size_t i, CovarianceNorm norm) const;

  // The whole state, for evaluators that keep a copy elsewhere (the GPU): per point, stride()
  // doubles: U, rank, samples, eigenvalues (L, ascending, 0 at or below the cut), eigenvectors
  // (L x L, as columns, row-major).
  const std::vector<double>& raw() const { return data_; }
  std::size_t stride() const { return stride_; }

  // Uncertainty of a point with rank k and pseudo-inverse norm s (see RankContinuation).
  double continued(int k, double s) const { return level_[k] + scale_[k] * s; }

 private:
  enum Slot { kU = 0, kRank = 1, kSamples = 2, kHeader = 3 };
  std::size_t lambda_offset() const { return kHeader; }
  std::size_t vectors_offset() const { return kHeader + L_; }
  const double* state(std::size_t i) const { return data_.data() + i * stride_; }
  double* state(std::size_t i) { return data_.data() + i * stride_; }
  template <int N>
  double gain_kernel(const double* s, const double* g, double rho) const;

  std::size_t points_;
  int L_;
  UncertaintyOptions options_;
  std::size_t stride_;
  double cut_;
  std::vector<double> level_, scale_;  // continuation per rank 0..L
  // Per point: U, rank, samples, eigenvalues (L, ascending), eigenvectors (L*L, columns,
  // row-major).
  std::vector<double> data_;
};

}  // namespace gonio::planner
