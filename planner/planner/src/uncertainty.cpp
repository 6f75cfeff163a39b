#include "gonio/planner/uncertainty.h"

#include <cmath>
#include <stdexcept>

#include "gonio/planner/symmetric_eigen.h"

namespace gonio::planner {

namespace {

constexpr int kMaxParameters = 16;

// Offset delta >= 0 of the smallest eigenvalue of diag(a) + rho y y^T above a[0], from the
// secular equation 1 + rho sum y2_i / (a_i - t) = 0 (a ascending, y2 = y^2). Working in the
// offset keeps relative accuracy when a spans many orders of magnitude.
//
// With w0 = rho y2_0, d_i = a_i - a_0 and h(x) = 1 + sum_{i>0} rho y2_i / (d_i - x), the root
// solves w0 / x = h(x) in (0, d_1). Each step replaces h by A + B / (d_1 - x), matching its value
// and slope at the current x, and solves that model exactly (a quadratic): exact when only one
// other eigenvalue matters, two or three steps otherwise.
//
// Three or more poles (w0 > 0, d1 > 0): the iteration below.
[[gnu::noinline]] double smallest_root_offset_iterated(const double* a, const double* y2, int m, double rho, double w0,
                                                       double d1);

inline double smallest_root_offset(const double* a, const double* y2, int m, double rho) {
  const double w0 = rho * y2[0];
  if (!(w0 > 0.0)) return 0.0;  // Deflated: a[0] stays an eigenvalue.
  if (m == 1) return w0;
  const double d1 = a[1] - a[0];  // the interlacing bound: the root cannot pass a[1]
  if (!(d1 > 0.0)) return 0.0;
  if (m == 2) {
    // The model is exact: w0 / x = 1 + w1 / (d1 - x), i.e. x^2 - (d1 + w1 + w0) x + w0 d1 = 0,
    // whose discriminant is (d1 - w0)^2 + w1 (w1 + 2 (d1 + w0)) without cancellation.
    const double w1 = rho * y2[1];
    const double q = d1 + w1 + w0;
    const double e = d1 - w0;
    const double disc = e * e + w1 * (w1 + 2.0 * (d1 + w0));
    return std::min(2.0 * w0 * d1 / (q + std::sqrt(disc)), d1);
  }
  return smallest_root_offset_iterated(a, y2, m, rho, w0, d1);
}

double smallest_root_offset_iterated(const double* a, const double* y2, int m, double rho, double w0, double d1) {
  double x = 0.0;
  const double w1 = rho * y2[1];
  for (int it = 0; it < 12; ++it) {
    // The model's terms directly: the pole at d1 is B's own; every farther pole i adds its
    // value and slope there, c_i (d_i - d1) / (d_i - x) to A and c_i gap^2 / (d_i - x) to B.
    const double gap = d1 - x;
    double A = 1.0, B = w1;
    for (int i = 2; i < m; ++i) {
      const double di = a[i] - a[0];
      const double r = 1.0 / (di - x);
      const double c = rho * y2[i] * r;
      A += c * (di - d1) * r;
      B += c * r * gap * gap;
    }
    // A x^2 - (A d1 + B + w0) x + w0 d1 = 0, smaller root in the stable form.
    const double q = A * d1 + B + w0;
    const double disc = std::max(0.0, q * q - 4.0 * A * w0 * d1);
    const double next = std::min(2.0 * w0 * d1 / (q + std::sqrt(disc)), d1);
    // The iteration converges quadratically: after a step of 1e-8 (relative), the new x is
    // within ~1e-16 of the root.
    const bool done = std::abs(next - x) <= 1e-8 * next;
    x = next;
    if (done) break;
  }
  return x;
}

double frobenius_of_inverse(const double* lambda, int n) {
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += 1.0 / (lambda[i] * lambda[i]);
  return std::sqrt(s);
}

}  // namespace

std::string UncertaintyOptions::validate() const {
  if (!(inf > 1.0) || !std::isfinite(inf)) return "inf must be a finite number > 1";
  if (!(max_angle > 0.0 && max_angle <= std::numbers::pi / 2)) return "max_angle must lie in (0, 90] degrees";
  return {};
}

int rank_of(const double* lambda, int L, const UncertaintyOptions& options) {
  const double cut = 1.0 / options.inf;
  int k = 0;
  for (int i = 0; i < L; ++i) k += lambda[i] > cut;
  return k;
}

double pseudo_inverse_norm(const double* lambda, int L, const UncertaintyOptions& options) {
  const int k = rank_of(lambda, L, options);
  if (k == 0) return 0.0;
  const double* range = lambda + (L - k);
  return options.norm == CovarianceNorm::two ? 1.0 / range[0] : frobenius_of_inverse(range, k);
}

double continuation_level(int k, int L, const UncertaintyOptions& options) {
  double level = 0.0;
  for (int j = k + 1; j <= L; ++j)
    level += options.continuation == RankContinuation::exponential ? options.inf * std::pow(10.0, L - j) : options.inf;
  return level;
}

double continuation_scale(int k, int L, const UncertaintyOptions& options) {
  return options.continuation == RankContinuation::exponential ? std::pow(10.0, L - k) : 1.0;
}

double rank_continued_uncertainty(const double* lambda, int L, const UncertaintyOptions& options) {
  const int k = rank_of(lambda, L, options);
  return continuation_level(k, L, options) +
         continuation_scale(k, L, options) * pseudo_inverse_norm(lambda, L, options);
}

double rank_continued_uncertainty_of(const double* H, int L, const UncertaintyOptions& options) {
  if (L > kMaxParameters) throw std::invalid_argument("too many model parameters");
  double lambda[kMaxParameters], v[kMaxParameters * kMaxParameters], work[kMaxParameters * kMaxParameters];
  symmetric_eigen(H, L, lambda, v, work);
  return rank_continued_uncertainty(lambda, L, options);
}

UncertaintyField::UncertaintyField(std::size_t points, int parameters, const UncertaintyOptions& options)
    : points_(points), L_(parameters), options_(options) {
  if (L_ < 1 || L_ > kMaxParameters) throw std::invalid_argument("a model must have between 1 and 16 parameters");
  if (auto why = options_.validate(); !why.empty()) throw std::invalid_argument(why);
  stride_ = kHeader + L_ * L_ + L_;
  cut_ = 1.0 / options_.inf;
  level_.resize(L_ + 1);
  scale_.resize(L_ + 1);
  for (int k = 0; k <= L_; ++k) {
    level_[k] = continuation_level(k, L_, options_);
    scale_[k] = continuation_scale(k, L_, options_);
  }
  data_.assign(points_ * stride_, 0.0);
  for (std::size_t i = 0; i < points_; ++i) {
    double* s = state(i);
    s[kU] = level_[0];
    double* v = s + vectors_offset();
    for (int r = 0; r < L_; ++r) v[r * L_ + r] = 1.0;
  }
}

void UncertaintyField::add_sample(std::size_t i, const double* g, double w) {
  if (!(w > 0.0)) return;
  const int L = L_;
  const double rho = options_.factor_two ? 2.0 * w : w;
  double* s = state(i);
  double* lambda = s + lambda_offset();
  double* V = s + vectors_offset();
  double z[kMaxParameters];
  for (int c = 0; c < L; ++c) {
    z[c] = 0.0;
    for (int r = 0; r < L; ++r) z[c] += V[r * L + c] * g[r];
  }
  double M[kMaxParameters * kMaxParameters] = {}, W[kMaxParameters * kMaxParameters],
                            work[kMaxParameters * kMaxParameters], mu[kMaxParameters];
  for (int r = 0; r < L; ++r)
    for (int c = 0; c < L; ++c) M[r * L + c] = rho * z[r] * z[c] + (r == c ? lambda[r] : 0.0);
  symmetric_eigen(M, L, mu, W, work);
  // V <- V W
  double Vn[kMaxParameters * kMaxParameters];
  for (int r = 0; r < L; ++r)
    for (int c = 0; c < L; ++c) {
      double acc = 0.0;
      for (int j = 0; j < L; ++j) acc += V[r * L + j] * W[j * L + c];
      Vn[r * L + c] = acc;
    }
  std::copy(Vn, Vn + L * L, V);
  for (int c = 0; c < L; ++c) lambda[c] = mu[c] > cut_ ? mu[c] : 0.0;
  const int k = rank_of(lambda, L, options_);
  s[kRank] = k;
  s[kSamples] += 1.0;
  s[kU] = continued(k, pseudo_inverse_norm(lambda, L, options_));
}

void UncertaintyField::hessian(std::size_t i, double* out) const {
  const double* lambda = eigenvalues(i);
  const double* V = state(i) + vectors_offset();
  for (int r = 0; r < L_; ++r)
    for (int c = 0; c < L_; ++c) {
      double acc = 0.0;
      for (int j = 0; j < L_; ++j) acc += V[r * L_ + j] * lambda[j] * V[c * L_ + j];
      out[r * L_ + c] = acc;
    }
}

double UncertaintyField::gain(std::size_t i, const double* g, double w) const {
  if (!(w > 0.0)) return 0.0;
  const double rho = options_.factor_two ? 2.0 * w : w;
  if (L_ == 4) return gain_kernel<4>(state(i), g, rho);
  return gain_kernel<0>(state(i), g, rho);
}

// The gain of one rank-one update from the cached eigen-decomposition H = V diag(lambda) V^T.
// In the eigenbasis the sample is z = V^T g. Its part in the null space (eigenvalues <= cut)
// can raise the rank by one; the rest shrinks the pseudo-inverse. Both are solved in closed
// form (Frobenius) or by one secular root (2-norm), each as a difference computed without
// cancellation.
template <int N>
double UncertaintyField::gain_kernel(const double* s, const double* g, double rho) const {
  const int L = N > 0 ? N : L_;
  const double* lambda = s + lambda_offset();
  const double* V = s + vectors_offset();
  const int k = static_cast<int>(s[kRank]);
  const int null = L - k;

  constexpr int kCap = N > 0 ? N : kMaxParameters;
  double z2[kCap] = {};
  for (int c = 0; c < L; ++c) {
    double zc = 0.0;
    for (int r = 0; r < L; ++r) zc += V[r * L + c] * g[r];
    z2[c] = zc * zc;
  }
  double n2 = 0.0;
  for (int c = 0; c < null; ++c) n2 += z2[c];
  const double* lr = lambda + null;  // range eigenvalues, ascending, > cut
  const double* zr2 = z2 + null;
  const bool two = options_.norm == CovarianceNorm::two;

  if (null > 0 && rho * n2 > cut_) {
    // The null part collapses to one direction with weight n2: the (k+1)-system
    // diag(0, lr) + rho y y^T, y^2 = (n2, zr2).
    double a[kCap + 1] = {}, y2[kCap + 1] = {};
    a[0] = 0.0;
    y2[0] = n2;
    for (int c = 0; c < k; ++c) {
      a[c + 1] = lr[c];
      y2[c + 1] = zr2[c];
    }
    const double t1 = smallest_root_offset(a, y2, k + 1, rho);
    if (t1 > cut_) {
      double after;
      if (two) {
        after = 1.0 / t1;
      } else {
        // Block inverse through the Schur complement (which is diag(lr)):
        //   [[alpha, -q^T], [-q, diag(1/lr)]], q = zr / (n lr), alpha = 1/(rho n2) + sum zr2/(n2 lr).
        double alpha = 1.0 / (rho * n2), q2 = 0.0, inv2 = 0.0;
        for (int c = 0; c < k; ++c) {
          alpha += zr2[c] / (n2 * lr[c]);
          q2 += zr2[c] / (n2 * lr[c] * lr[c]);
          inv2 += 1.0 / (lr[c] * lr[c]);
        }
        after = std::sqrt(alpha * alpha + 2.0 * q2 + inv2);
      }
      return s[kU] - continued(k + 1, after);
    }
  }
  if (k == 0) return 0.0;

  double shrink;  // ||H^+|| - ||(H + rho g g^T)^+|| within the range
  if (two) {
    const double d = smallest_root_offset(lr, zr2, k, rho);
    shrink = d / (lr[0] * (lr[0] + d));
  } else {
    // Sherman-Morrison: C' = C - c u u^T, u = C g, c = rho / (1 + rho g^T C g), so
    // ||C||F^2 - ||C'||F^2 = 2c u^T C u - c^2 |u|^4, which is >= c u^T C u > 0.
    double sg = 0.0, u2 = 0.0, ucu = 0.0, f2 = 0.0;
    for (int c = 0; c < k; ++c) {
      const double inv = 1.0 / lr[c];
      sg += zr2[c] * inv;
      u2 += zr2[c] * inv * inv;
      ucu += zr2[c] * inv * inv * inv;
      f2 += inv * inv;
    }
    const double cc = rho / (1.0 + rho * sg);
    const double drop = 2.0 * cc * ucu - cc * cc * u2 * u2;
    const double before = std::sqrt(f2);
    const double after = std::sqrt(std::max(0.0, f2 - drop));
    shrink = drop / (before + after);
  }
  return scale_[k] * shrink;
}

void UncertaintyField::covariance_singular_values(std::size_t i, double* out) const {
  const double* lambda = eigenvalues(i);
  const int k = rank(i);
  // H^+ has 1/lambda for the range eigenvalues; ascending means largest lambda first.
  for (int j = 0; j < L_ - k; ++j) out[j] = 0.0;
  for (int j = 0; j < k; ++j) out[L_ - k + j] = 1.0 / lambda[L_ - 1 - j];
}

double UncertaintyField::covariance_norm(std::size_t i, CovarianceNorm norm) const {
  UncertaintyOptions o = options_;
  o.norm = norm;
  return pseudo_inverse_norm(eigenvalues(i), L_, o);
}

}  // namespace gonio::planner
