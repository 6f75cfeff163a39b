#include "gonio/fit/fit.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <mutex>
#include <numbers>
#include <numeric>
#include <random>
#include <stdexcept>
#include <tuple>

#include <ceres/ceres.h>
#include <Eigen/Dense>

namespace gonio::fit {

std::string FitOptions::validate() const {
  if (max_clusters < 1 || max_clusters > 64) return "max_clusters must lie in [1, 64]";
  if (max_lobes < 1 || max_lobes > 3) return "max_lobes must lie in [1, 3]";
  if (min_cluster_texels < 1) return "min_cluster_texels must be at least 1";
  if (initial_clusters < 1) return "initial_clusters must be at least 1";
  if (rounds < 0 || rounds > 20) return "rounds must lie in [0, 20]";
  if (min_samples < 1) return "min_samples must be >= 1";
  if (max_cluster_samples < 100) return "max_cluster_samples must be >= 100";
  if (!(relative_noise >= 0) || !(absolute_noise > 0) || !std::isfinite(relative_noise) ||
      !std::isfinite(absolute_noise))
    return "the noise model needs relative_noise >= 0 and absolute_noise > 0";
  if (!(split_gain >= 0 && split_gain < 1)) return "split_gain must lie in [0, 1)";
  if (!(min_lobe_contrast >= 0) || !std::isfinite(min_lobe_contrast))
    return "min_lobe_contrast must be a finite number >= 0";
  if (!(min_brdf_contrast >= 0) || !std::isfinite(min_brdf_contrast))
    return "min_brdf_contrast must be a finite number >= 0";
  if (!(split_significance >= 0) || !std::isfinite(split_significance))
    return "split_significance must be a finite number >= 0";
  if (!(max_exponent > 1) || !std::isfinite(max_exponent)) return "max_exponent must be > 1";
  if (!(huber > 0) || !std::isfinite(huber)) return "huber must be > 0";
  if (!(lobe_prior >= 0) || !std::isfinite(lobe_prior)) return "lobe_prior must be a finite number >= 0";
  if (!(mirror_prior >= 0) || !std::isfinite(mirror_prior)) return "mirror_prior must be a finite number >= 0";
  if (!(colour_prior >= 0) || !std::isfinite(colour_prior)) return "colour_prior must be a finite number >= 0";
  if (!(colour_tolerance > 0) || !std::isfinite(colour_tolerance)) return "colour_tolerance must be > 0";
  return {};
}

double lafortune_lobe(const Lobe& l, const float wi[3], const float wo[3]) {
  const double base = l.c_xy * (double(wi[0]) * wo[0] + double(wi[1]) * wo[1]) + l.c_z * double(wi[2]) * wo[2];
  return base > 1e-12 ? std::exp(std::min(300.0, l.n * std::log(base))) : 0.0;
}

double lafortune_lobes(std::span<const Lobe> lobes, const float wi[3], const float wo[3]) {
  double sum = 0;
  for (const Lobe& l : lobes) sum += lafortune_lobe(l, wi, wo);
  return sum;
}

double lobe_contrast(const Lobe& a, const Lobe& b) {
  double contrast = (a.n > 0 && b.n > 0) ? std::abs(std::log(a.n / b.n)) : std::numeric_limits<double>::infinity();
  // Log values, without the exponential's underflow or cap; a base at or below the lobe's guard
  // counts as the guard (a lobe of 0 there).
  for (double theta : {0.0, std::numbers::pi / 6, std::numbers::pi / 3}) {
    const double s2 = std::pow(std::sin(theta), 2),
                 c2 = std::pow(std::cos(theta), 2);  // the mirror direction: wi.xy . wo.xy = -s2
    const double base_a = -a.c_xy * s2 + a.c_z * c2, base_b = -b.c_xy * s2 + b.c_z * c2;
    if (!(base_a > 1e-12) && !(base_b > 1e-12)) continue;  // both 0 there
    contrast =
        std::max(contrast, std::abs(a.n * std::log(std::max(1e-12, base_a)) - b.n * std::log(std::max(1e-12, base_b))));
  }
  return contrast;
}

std::string describe(std::span<const Lobe> lobes) {
  std::string out;
  char buf[96];
  for (const Lobe& l : lobes) {
    std::snprintf(buf, sizeof buf, "%s(%.4f, %.4f, %.2f)", out.empty() ? "" : " + ", l.c_xy, l.c_z, l.n);
    out += buf;
  }
  return out;
}

double lobe_contrast(std::span<const Lobe> a, std::span<const Lobe> b) {
  if (a.size() != b.size()) return std::numeric_limits<double>::infinity();
  double contrast = 0;
  for (std::size_t j = 0; j < a.size(); ++j) contrast = std::max(contrast, lobe_contrast(a[j], b[j]));
  return contrast;
}

double brdf_contrast(const ClusterFit& a, const ClusterFit& b) {
  // Mirror directions from the normal to grazing, back-scatter, and across the plane of incidence.
  static const auto probes = [] {
    std::vector<std::pair<std::array<float, 3>, std::array<float, 3>>> p;
    auto dir = [](double theta_deg, double phi_deg) {
      const double t = theta_deg * std::numbers::pi / 180, f = phi_deg * std::numbers::pi / 180;
      return std::array<float, 3>{float(std::sin(t) * std::cos(f)), float(std::sin(t) * std::sin(f)),
                                  float(std::cos(t))};
    };
    for (double t : {0.0, 30.0, 60.0, 75.0}) p.push_back({dir(t, 0), dir(t, 180)});
    for (double t : {30.0, 60.0}) p.push_back({dir(t, 0), dir(t, 0)});
    p.push_back({dir(45, 0), dir(45, 90)});
    return p;
  }();
  const std::size_t channels = std::min(a.diffuse.size(), b.diffuse.size());
  double contrast = 0;
  for (const auto& [wi, wo] : probes) {
    const double la = lafortune_lobes(a.lobes, wi.data(), wo.data()),
                 lb = lafortune_lobes(b.lobes, wi.data(), wo.data());
    for (std::size_t c = 0; c < channels; ++c) {
      const double fa = a.diffuse[c] + la, fb = b.diffuse[c] + lb;
      if (fa == fb) continue;  // both 0 there, say
      if (!(fa > 0) || !(fb > 0)) return std::numeric_limits<double>::infinity();
      contrast = std::max(contrast, std::abs(std::log(fa / fb)));
    }
  }
  return contrast;
}

std::size_t SvbrdfFit::fitted() const {
  return static_cast<std::size_t>(std::count_if(cluster.begin(), cluster.end(), [](int k) { return k >= 0; }));
}

std::size_t SvbrdfFit::fitted_alone() const {
  return static_cast<std::size_t>(std::count(how.begin(), how.end(), TexelFit::own));
}

std::array<double, 4> SvbrdfFit::beta(std::size_t i, std::size_t j) const {
  const auto& lobes = clusters[static_cast<std::size_t>(cluster[i])].lobes;
  double rho = 0;
  if (j == 0)
    for (int c = 0; c < channels; ++c) rho += diffuse[i * channels + c] / channels;
  if (j >= lobes.size()) return {rho, 0.0, 0.0, 1.0};
  const Lobe& l = lobes[j];
  const double k = scale[i] > 0 ? std::pow(double(scale[i]), 1.0 / l.n) : 0.0;
  return {rho, l.c_xy * k, l.c_z * k, l.n};
}

std::size_t SvbrdfFit::max_lobes() const {
  std::size_t most = 0;
  for (const auto& c : clusters) most = std::max(most, c.lobes.size());
  return most;
}

double SvbrdfFit::value(std::size_t i, int c, const float wi[3], const float wo[3]) const {
  return rho(i, c) + scale[i] * lafortune_lobes(clusters[static_cast<std::size_t>(cluster[i])].lobes, wi, wo);
}

std::vector<double> SvbrdfFit::planner_beta(std::span<const double> fallback) const {
  if (fallback.size() != 4) throw std::invalid_argument("the fallback takes 4 Lafortune parameters");
  std::vector<double> out(texels() * 4);
  for (std::size_t i = 0; i < texels(); ++i) {
    const auto b = is_fitted(i) ? beta(i) : std::array<double, 4>{fallback[0], fallback[1], fallback[2], fallback[3]};
    std::copy(b.begin(), b.end(), &out[4 * i]);
  }
  return out;
}

namespace {

// The lobe, differentiable; its value and derivatives are 0 where the base is (nearly) 0, so
// d/dN = base^N ln(base) never meets 0 * -inf.
// Past e^300 the lobe is held there (its derivatives 0): a trial step far beyond any highlight
// (c = 10, N = 500) stays finite, costs what it should, and is refused.
template <typename T>
T lobe_of(const T* lobe, const double* wi, const double* wo) {
  const T base = lobe[0] * (wi[0] * wo[0] + wi[1] * wo[1]) + lobe[1] * (wi[2] * wo[2]);
  if (!(base > T(1e-12))) return T(0.0);
  const T e = lobe[2] * log(base);
  return e < T(300.0) ? exp(e) : T(std::exp(300.0));
}

// Ceres reports through glog; its warnings (a rank-deficient covariance, which the split
// handles; a refused trial step) are not a daemon's news. Errors still print. Set once, when a
// fit is first made, not when the library is loaded.
void quiet_ceres() {
  static std::once_flag once;
  std::call_once(once, [] { FLAGS_minloglevel = std::max(FLAGS_minloglevel, 2); });
}

struct SampleTerm {
  double wi[3], wo[3];
  double value, inv_sigma;       // sqrt(weight) / sigma
  double offset = 0, scale = 1;  // the texel's own diffuse and lobe weight (lobe-only fits)
};

// value ~ rho + lobes: the cluster's diffuse (one channel) and its L lobes (one block of 3 L)
// together.
template <int L>
struct DiffuseLobesResidual {
  SampleTerm s;
  template <typename T>
  bool operator()(const T* rho, const T* lobes, T* r) const {
    T sum = rho[0];
    for (int j = 0; j < L; ++j) sum += lobe_of(lobes + 3 * j, s.wi, s.wo);
    r[0] = (sum - s.value) * s.inv_sigma;
    return true;
  }
};
// The prior on a lobe's shape: its mirror peak as high at grazing angles as at the normal
// (c_xy = -c_z), within a tenth. The ratio of the two is (|c_xy| / c_z)^N, about
// e^(N (|c_xy| / c_z - 1)): the residual is that exponent in tenths. It decides only what the
// samples leave open, the lobe at angles no view measured, which a sharp lobe would otherwise
// take to any height from a small excess of c_xy. Its loss (prior_loss) is Cauchy's: a lobe the
// samples show far from the mirror shape (a Fresnel rise of e^30) costs some eighty samples'
// worth, not the ninety thousand of a quadratic, which held such lobes to the mirror shape.
// One prior a lobe (j of L), each with its own loss.
template <int L>
struct MirrorPrior {
  int j;
  template <typename T>
  bool operator()(const T* lobes, T* r) const {
    using std::abs;
    const T* lobe = lobes + 3 * j;
    r[0] = lobe[2] * (lobe[0] + lobe[1]) / (T(0.1) * abs(lobe[1]) + T(1e-3));
    return true;
  }
};
// The prior holds a lobe quadratically within e^(+-0.3) of the mirror shape (3 tenths), and by
// a logarithm beyond.
constexpr double kPriorReach = 3.0;
// Weighted as `weight` samples near the mirror shape, a logarithm of the residual beyond it.
ceres::ScaledLoss prior_loss(double weight) {
  return ceres::ScaledLoss(new ceres::CauchyLoss(kPriorReach), weight, ceres::TAKE_OWNERSHIP);
}

// value ~ offset + scale * lobes: the lobes alone, each texel's diffuse and weight held.
template <int L>
struct LobesResidual {
  SampleTerm s;
  template <typename T>
  bool operator()(const T* lobes, T* r) const {
    T sum = T(0.0);
    for (int j = 0; j < L; ++j) sum += lobe_of(lobes + 3 * j, s.wi, s.wo);
    r[0] = (s.offset + s.scale * sum - s.value) * s.inv_sigma;
    return true;
  }
};

// A cluster's lobes as one parameter block (c_xy, c_z, N of each) and back.
std::vector<double> lobe_block(const std::vector<Lobe>& lobes) {
  std::vector<double> x;
  for (const Lobe& l : lobes) x.insert(x.end(), {l.c_xy, l.c_z, l.n});
  return x;
}
void from_block(const std::vector<double>& x, std::vector<Lobe>& lobes) {
  for (std::size_t j = 0; j < lobes.size(); ++j) lobes[j] = {x[3 * j], x[3 * j + 1], x[3 * j + 2]};
}

class Fitter {
 public:
  Fitter(std::span<const Sample> samples, std::size_t texels, int channels, const FitOptions& o)
      : samples_(samples), channels_(channels), o_(o), begin_(texels + 1, 0) {
    for (const Sample& s : samples) ++begin_[s.texel + 1];
    std::partial_sum(begin_.begin(), begin_.end(), begin_.begin());
    order_.resize(samples.size());
    std::vector<std::size_t> at(begin_.begin(), begin_.end() - 1);
    for (std::size_t k = 0; k < samples.size(); ++k) order_[at[samples[k].texel]++] = k;
  }

  std::size_t count(std::size_t i) const { return begin_[i + 1] - begin_[i]; }
  double sigma(double v) const { return o_.relative_noise * std::abs(v) + o_.absolute_noise; }
  template <typename Fn>
  void for_samples(std::size_t i, Fn&& fn) const {
    for (std::size_t k = begin_[i]; k < begin_[i + 1]; ++k) fn(samples_[order_[k]]);
  }

  // Median value per channel: the diffuse colour, as highlights touch few samples.
  std::vector<double> median_colour(std::size_t i) const {
    std::vector<double> out(channels_);
    std::vector<float> v;
    for (int c = 0; c < channels_; ++c) {
      v.clear();
      for_samples(i, [&](const Sample& s) { v.push_back(s.value[c]); });
      std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
      out[c] = v[v.size() / 2];
    }
    return out;
  }

  // The texel's own diffuse colour and lobes' weight for given lobes: non-negative least squares,
  // exact by trying every set of free unknowns (at most 4).
  double texel_fit(std::size_t i, std::span<const Lobe> lobes, std::vector<double>& rho, double& t) const {
    const int C = channels_, n = C + 1;
    Eigen::Matrix4d A = Eigen::Matrix4d::Zero();
    Eigen::Vector4d b = Eigen::Vector4d::Zero();
    double vv = 0;
    for_samples(i, [&](const Sample& s) {
      const double l = lafortune_lobes(lobes, s.wi, s.wo);
      for (int c = 0; c < C; ++c) {
        const double sg = sigma(s.value[c]), a = s.weight / (sg * sg), v = s.value[c];
        A(c, c) += a;
        A(c, C) += a * l;
        A(C, C) += a * l * l;
        b[c] += a * v;
        b[C] += a * l * v;
        vv += a * v * v;
      }
    });
    for (int c = 0; c < C; ++c) A(C, c) = A(c, C);
    // The prior t ~ 1, weighted as lobe_prior mean samples: (t - 1)^2 lambda.
    const double lambda = o_.lobe_prior * A.trace() / std::max<std::size_t>(1, count(i)) / C;
    A(C, C) += lambda;
    b[C] += lambda;
    vv += lambda;
    double best = std::numeric_limits<double>::infinity();
    Eigen::Vector4d x_best = Eigen::Vector4d::Zero();
    for (int mask = 0; mask < (1 << n); ++mask) {
      std::vector<int> free;
      for (int j = 0; j < n; ++j)
        if (mask >> j & 1) free.push_back(j);
      Eigen::Vector4d x = Eigen::Vector4d::Zero();
      if (!free.empty()) {
        const int m = static_cast<int>(free.size());
        Eigen::MatrixXd Af(m, m);
        Eigen::VectorXd bf(m);
        for (int r = 0; r < m; ++r) {
          bf[r] = b[free[r]];
          for (int c = 0; c < m; ++c) Af(r, c) = A(free[r], free[c]);
        }
        if (std::abs(Af.determinant()) < 1e-300) continue;
        const Eigen::VectorXd xf = Af.ldlt().solve(bf);
        if ((xf.array() < 0).any() || !xf.allFinite()) continue;
        for (int r = 0; r < m; ++r) x[free[r]] = xf[r];
      }
      double cost = vv;
      for (int r = 0; r < n; ++r) {
        cost -= 2 * b[r] * x[r];
        for (int c = 0; c < n; ++c) cost += x[r] * A(r, c) * x[c];
      }
      if (cost < best) {
        best = cost;
        x_best = x;
      }
    }
    rho.assign(x_best.data(), x_best.data() + C);
    t = x_best[C];
    return std::max(0.0, best);
  }

  // A texel's diffuse colour under `lobe` at weight 1 (too few samples for the weight too): each
  // channel's weighted mean of value - lobe, not below 0. Returns the cost, with the colour's
  // distance from `colour` (a cluster's diffuse) in units of colour_tolerance, weighted as
  // colour_prior samples.
  double texel_diffuse(std::size_t i, std::span<const Lobe> lobes, const std::vector<double>& colour,
                       std::vector<double>& rho) const {
    std::vector<double> sw(channels_, 0.0), swr(channels_, 0.0);
    for_samples(i, [&](const Sample& s) {
      const double l = lafortune_lobes(lobes, s.wi, s.wo);
      for (int c = 0; c < channels_; ++c) {
        const double sg = sigma(s.value[c]), a = s.weight / (sg * sg);
        sw[c] += a;
        swr[c] += a * (s.value[c] - l);
      }
    });
    rho.assign(channels_, 0.0);
    for (int c = 0; c < channels_; ++c) rho[c] = sw[c] > 0 ? std::max(0.0, swr[c] / sw[c]) : 0.0;
    double cost = 0;
    for_samples(i, [&](const Sample& s) {
      const double l = lafortune_lobes(lobes, s.wi, s.wo);
      for (int c = 0; c < channels_; ++c) {
        const double r = (rho[c] + l - s.value[c]) / sigma(s.value[c]);
        cost += s.weight * r * r;
      }
    });
    for (int c = 0; c < channels_; ++c) {
      const double tolerance = o_.colour_tolerance * colour[c] + 10 * o_.absolute_noise;
      cost += o_.colour_prior * std::pow((rho[c] - colour[c]) / tolerance, 2);
    }
    return cost;
  }

  // Samples of a cluster's texels, at most max_cluster_samples, evenly strided (deterministic).
  std::vector<std::size_t> cluster_samples(const std::vector<std::size_t>& texels) const {
    std::size_t total = 0;
    for (auto i : texels) total += count(i);
    const std::size_t stride = std::max<std::size_t>(1, (total + o_.max_cluster_samples - 1) / o_.max_cluster_samples);
    std::vector<std::size_t> out;
    std::size_t k = 0;
    for (auto i : texels)
      for (std::size_t j = begin_[i]; j < begin_[i + 1]; ++j, ++k)
        if (k % stride == 0) out.push_back(order_[j]);
    return out;
  }

  SampleTerm term(const Sample& s, int c) const {
    SampleTerm t;
    for (int k = 0; k < 3; ++k) {
      t.wi[k] = s.wi[k];
      t.wo[k] = s.wo[k];
    }
    t.value = s.value[c];
    t.inv_sigma = std::sqrt(double(s.weight)) / sigma(s.value[c]);
    return t;
  }

  void bound_lobes(ceres::Problem& p, double* lobes, int count) const {
    for (int j = 0; j < count; ++j) {
      p.SetParameterLowerBound(lobes, 3 * j, -10.0);
      p.SetParameterUpperBound(lobes, 3 * j, 10.0);
      p.SetParameterLowerBound(lobes, 3 * j + 1, -10.0);
      p.SetParameterUpperBound(lobes, 3 * j + 1, 10.0);
      p.SetParameterLowerBound(lobes, 3 * j + 2, 1.0);
      p.SetParameterUpperBound(lobes, 3 * j + 2, o_.max_exponent);
    }
  }

  template <int L>
  void add_priors(ceres::Problem& p, ceres::LossFunction* prior, double* lobes) const {
    if (o_.mirror_prior > 0)
      for (int j = 0; j < L; ++j)
        p.AddResidualBlock(new ceres::AutoDiffCostFunction<MirrorPrior<L>, 1, 3 * L>(new MirrorPrior<L>{j}), prior,
                           lobes);
  }

  static ceres::Solver::Options solver_options() {
    ceres::Solver::Options s;
    s.linear_solver_type = ceres::DENSE_QR;
    s.max_num_iterations = 60;
    s.num_threads = 1;  // the same answer on every machine and run
    s.logging_type = ceres::SILENT;
    return s;
  }

  // The cluster's diffuse and lobes together; returns the robust cost. With `covariance`, also
  // the lobes' 3 L x 3 L covariance (0 where Ceres cannot estimate it).
  double fit_diffuse_lobe(const std::vector<std::size_t>& texels, ClusterFit& c,
                          Eigen::MatrixXd* covariance = nullptr) const {
    switch (c.lobes.size()) {
      case 1:
        return fit_diffuse_lobes<1>(texels, c, covariance);
      case 2:
        return fit_diffuse_lobes<2>(texels, c, covariance);
      case 3:
        return fit_diffuse_lobes<3>(texels, c, covariance);
      default:
        throw std::logic_error("a cluster has 1 to 3 lobes");
    }
  }

  template <int L>
  double fit_diffuse_lobes(const std::vector<std::size_t>& texels, ClusterFit& c, Eigen::MatrixXd* covariance) const {
    const auto picked = cluster_samples(texels);
    ceres::Problem::Options po;
    po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem p(po);
    ceres::HuberLoss loss(o_.huber);
    ceres::ScaledLoss prior = prior_loss(o_.mirror_prior);
    std::vector<double> lobes = lobe_block(c.lobes);
    c.diffuse.resize(channels_);
    for (std::size_t k : picked)
      for (int ch = 0; ch < channels_; ++ch)
        p.AddResidualBlock(new ceres::AutoDiffCostFunction<DiffuseLobesResidual<L>, 1, 1, 3 * L>(
                               new DiffuseLobesResidual<L>{term(samples_[k], ch)}),
                           &loss, &c.diffuse[ch], lobes.data());
    if (picked.empty()) {
      if (covariance) *covariance = Eigen::MatrixXd::Zero(3 * L, 3 * L);
      return 0;
    }
    add_priors<L>(p, &prior, lobes.data());
    for (int ch = 0; ch < channels_; ++ch) p.SetParameterLowerBound(&c.diffuse[ch], 0, 0.0);
    bound_lobes(p, lobes.data(), L);
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options(), &p, &summary);
    from_block(lobes, c.lobes);
    if (covariance) {
      ceres::Covariance::Options co;
      co.num_threads = 1;
      ceres::Covariance cov(co);
      std::vector<std::pair<const double*, const double*>> blocks = {{lobes.data(), lobes.data()}};
      Eigen::Matrix<double, 3 * L, 3 * L, Eigen::RowMajor> m;
      if (cov.Compute(blocks, &p) && cov.GetCovarianceBlock(lobes.data(), lobes.data(), m.data()))
        *covariance = m;
      else
        *covariance = Eigen::MatrixXd::Zero(3 * L, 3 * L);
    }
    return summary.final_cost;
  }

  // The lobes alone against each texel's own diffuse and weight.
  void fit_lobe(const std::vector<std::size_t>& texels, const std::vector<std::vector<double>>& rho,
                const std::vector<double>& t, std::vector<Lobe>& lobes) const {
    switch (lobes.size()) {
      case 1:
        return fit_lobes<1>(texels, rho, t, lobes);
      case 2:
        return fit_lobes<2>(texels, rho, t, lobes);
      case 3:
        return fit_lobes<3>(texels, rho, t, lobes);
      default:
        throw std::logic_error("a cluster has 1 to 3 lobes");
    }
  }

  template <int L>
  void fit_lobes(const std::vector<std::size_t>& texels, const std::vector<std::vector<double>>& rho,
                 const std::vector<double>& t, std::vector<Lobe>& l) const {
    ceres::Problem::Options po;
    po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem p(po);
    ceres::HuberLoss loss(o_.huber);
    ceres::ScaledLoss prior = prior_loss(o_.mirror_prior);
    std::vector<double> lobes = lobe_block(l);
    const auto picked = cluster_samples(texels);
    std::size_t added = 0;
    for (std::size_t k : picked) {
      const Sample& s = samples_[k];
      const auto pos =
          static_cast<std::size_t>(std::lower_bound(texels.begin(), texels.end(), s.texel) - texels.begin());
      if (!(t[pos] > 0)) continue;
      for (int ch = 0; ch < channels_; ++ch) {
        SampleTerm term_ = term(s, ch);
        term_.offset = rho[pos][ch];
        term_.scale = t[pos];
        p.AddResidualBlock(new ceres::AutoDiffCostFunction<LobesResidual<L>, 1, 3 * L>(new LobesResidual<L>{term_}),
                           &loss, lobes.data());
        ++added;
      }
    }
    if (added < 3 * L) return;
    add_priors<L>(p, &prior, lobes.data());
    bound_lobes(p, lobes.data(), L);
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options(), &p, &summary);
    from_block(lobes, l);
  }

  // A lobe of shape (c_xy / c_z = -ratio, n) scaled to the samples beside the lobes `held`
  // (kept as they are), each channel's diffuse with it, by linear least squares (the scale
  // c_z^n and the diffuse enter linearly): c's diffuse and lobes (held, then the new one), and
  // their cost.
  double shape_cost(const std::vector<std::size_t>& picked, double ratio, double n, const std::vector<Lobe>& held,
                    ClusterFit& c) const {
    const int C = channels_;
    Eigen::Matrix4d A = Eigen::Matrix4d::Zero();
    Eigen::Vector4d b = Eigen::Vector4d::Zero();
    for (std::size_t k : picked) {
      const Sample& s = samples_[k];
      const double u = -ratio * (s.wi[0] * s.wo[0] + s.wi[1] * s.wo[1]) + s.wi[2] * s.wo[2];
      const double g = u > 0 ? std::pow(u, n) : 0.0;
      const double rest = lafortune_lobes(held, s.wi, s.wo);
      for (int ch = 0; ch < C; ++ch) {
        const double sg = sigma(s.value[ch]), a = s.weight / (sg * sg), v = s.value[ch] - rest;
        A(ch, ch) += a;
        A(ch, C) += a * g;
        A(C, C) += a * g * g;
        b[ch] += a * v;
        b[C] += a * g * v;
      }
    }
    for (int ch = 0; ch < C; ++ch) A(C, ch) = A(ch, C);
    const int m = C + 1;
    Eigen::VectorXd x = A.topLeftCorner(m, m).ldlt().solve(b.head(m));
    if (!x.allFinite() || x[C] <= 0) {  // no lobe of this shape: the diffuse alone
      x.setZero();
      for (int ch = 0; ch < C; ++ch) x[ch] = A(ch, ch) > 0 ? b[ch] / A(ch, ch) : 0.0;
    }
    for (int ch = 0; ch < C; ++ch) x[ch] = std::max(0.0, x[ch]);
    const double cz =
        std::clamp(x[C] > 0 ? std::pow(x[C], 1.0 / n) : 1e-3, 1e-3, 10.0 / std::max(1.0, std::abs(ratio)));
    c.diffuse.assign(x.data(), x.data() + C);
    c.lobes = held;
    c.lobes.push_back({-ratio * cz, cz, n});
    double cost = 0;
    for (std::size_t k : picked) {
      const Sample& s = samples_[k];
      const double l = lafortune_lobes(c.lobes, s.wi, s.wo);
      for (int ch = 0; ch < C; ++ch) {
        const double r = (c.diffuse[ch] + l - s.value[ch]) / sigma(s.value[ch]);
        cost += s.weight * r * r;
      }
    }
    return cost;
  }

  // A lobe the fit lost: N at a bound, or nowhere above the noise, while the samples hold a
  // highlight (values far above the cluster's diffuse).
  bool lost_highlight(const std::vector<std::size_t>& texels, const ClusterFit& c) const {
    const auto picked = cluster_samples(texels);
    std::size_t bright = 0, shown = 0;
    for (std::size_t k : picked) {
      const Sample& s = samples_[k];
      const double l = lafortune_lobes(c.lobes, s.wi, s.wo);
      for (int ch = 0; ch < channels_; ++ch) {
        const double excess = s.value[ch] - c.diffuse[ch];
        if (excess > 5 * sigma(s.value[ch])) {
          ++bright;
          shown += l > 0.5 * excess;
        }
      }
    }
    const bool at_bound = degenerate(c) || c.lobes.front().n <= 1.001;
    return bright >= std::max<std::size_t>(10, picked.size() / 200) && (at_bound || shown * 4 < bright);
  }

  // How far apart two clusters' BRDFs (diffuse and lobes) are where both were measured: samples
  // of either binned by their half-angle and difference-angle coordinates (theta_h on a
  // square-root scale, theta_d, phi_d), and in each bin that holds samples of both, the two
  // BRDFs' means over those samples compared; the largest |ln| ratio over bins and channels (0
  // where no bin is shared). Two halves of one material under a model that cannot hold it fit
  // each its own directions, and differ where only one of them was seen: there, no sample tells
  // which is right. (The models' means, not the samples', so the bins' noise does not count.)
  double measured_contrast(const std::vector<std::size_t>& ta, const ClusterFit& a, const std::vector<std::size_t>& tb,
                           const ClusterFit& b) const {
    constexpr int kTheta = 10, kDiff = 9, kPhi = 6, kBins = kTheta * kDiff * kPhi;
    constexpr std::size_t kLeast = 3;  // samples of each cluster a shared bin holds
    auto bin = [](const Sample& s) {
      const Eigen::Vector3d wi(s.wi[0], s.wi[1], s.wi[2]), wo(s.wo[0], s.wo[1], s.wo[2]);
      const Eigen::Vector3d h = (wi + wo).normalized();
      const double th = std::acos(std::clamp(h.z(), -1.0, 1.0)), td = std::acos(std::clamp(wi.dot(h), -1.0, 1.0));
      // phi_d: wi's azimuth about h, from the plane of h and the normal (0 .. pi: reciprocity).
      Eigen::Vector3d u = Eigen::Vector3d::UnitZ() - h * h.z();
      if (u.norm() < 1e-9) u = Eigen::Vector3d::UnitX() - h * h.x();
      u.normalize();
      const Eigen::Vector3d v = h.cross(u);
      const double pd = std::abs(std::atan2(wi.dot(v), wi.dot(u)));
      const int i = std::min(kTheta - 1, static_cast<int>(std::sqrt(th / (std::numbers::pi / 2)) * kTheta));
      const int j = std::min(kDiff - 1, static_cast<int>(td / (std::numbers::pi / 2) * kDiff));
      const int k = std::min(kPhi - 1, static_cast<int>(pd / std::numbers::pi * kPhi));
      return static_cast<std::size_t>((i * kDiff + j) * kPhi + k);
    };
    const auto sa = cluster_samples(ta), sb = cluster_samples(tb);
    std::vector<std::size_t> na(kBins, 0), nb(kBins, 0);
    for (std::size_t k : sa) ++na[bin(samples_[k])];
    for (std::size_t k : sb) ++nb[bin(samples_[k])];
    std::vector<double> fa(kBins * channels_, 0.0), fb = fa;
    for (const auto* picked : {&sa, &sb})
      for (std::size_t k : *picked) {
        const Sample& s = samples_[k];
        const std::size_t at = bin(s);
        if (na[at] < kLeast || nb[at] < kLeast) continue;
        const double la = lafortune_lobes(a.lobes, s.wi, s.wo), lb = lafortune_lobes(b.lobes, s.wi, s.wo);
        for (int c = 0; c < channels_; ++c) {
          fa[at * channels_ + c] += a.diffuse[c] + la;
          fb[at * channels_ + c] += b.diffuse[c] + lb;
        }
      }
    bool shared = false;
    for (std::size_t at = 0; at < kBins; ++at) shared = shared || (na[at] >= kLeast && nb[at] >= kLeast);
    if (!shared) return std::numeric_limits<double>::infinity();  // no direction says they are alike
    double contrast = 0;
    for (std::size_t at = 0; at < fa.size(); ++at) {
      if (fa[at] == fb[at]) continue;  // not shared, or equal
      if (!(fa[at] > 0) || !(fb[at] > 0)) return std::numeric_limits<double>::infinity();
      contrast = std::max(contrast, std::abs(std::log(fa[at] / fb[at])));
    }
    return contrast;
  }

  // A lobe at the exponent's upper bound: a peak no sample holds.
  bool degenerate(const ClusterFit& c) const {
    return std::any_of(c.lobes.begin(), c.lobes.end(), [&](const Lobe& l) { return l.n >= 0.999 * o_.max_exponent; });
  }

  // Lobe shapes broad to sharp (N), each scaled to the samples beside the lobes `held`, the
  // `refined` that fit best refined with them by Ceres (all c's lobes and its diffuse), the best
  // kept in c (and, with none held, the shape it began from as c.start): its cost.
  double fit_shapes(const std::vector<std::size_t>& texels, std::span<const double> ratios,
                    const std::vector<Lobe>& held, std::size_t refined, ClusterFit& c) const {
    static constexpr double kExponents[] = {2, 5, 12, 30, 80, 200};
    const auto picked = cluster_samples(texels);
    std::vector<std::pair<double, ClusterFit>> shapes;
    for (double n : kExponents)
      for (double r : ratios) {
        ClusterFit trial = c;
        const double cost = shape_cost(picked, r, std::min(n, o_.max_exponent), held, trial);
        shapes.emplace_back(cost, trial);
      }
    std::stable_sort(shapes.begin(), shapes.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    double best_cost = std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < std::min(refined, shapes.size()); ++k) {
      ClusterFit trial = shapes[k].second;
      const double cost = fit_diffuse_lobe(texels, trial);
      if (cost < best_cost) {
        best_cost = cost;
        c = trial;
        if (held.empty()) c.start = shapes[k].second.lobes.back();
      }
    }
    return best_cost;
  }

  // From lobe shapes broad to sharp, each as a mirror lobe and rising towards grazing
  // (|c_xy| / c_z above 1, as Fresnel makes real lobes), each scaled to the samples: the three
  // that fit best refined by Ceres, the best kept, as c's one lobe.
  double fit_cold(const std::vector<std::size_t>& texels, ClusterFit& c) const {
    static constexpr double kRatios[] = {1.0, 1.25, 1.5};
    return fit_shapes(texels, kRatios, {}, 3, c);
  }

  // One more lobe for cluster c (its texels sorted, c fitted to them) where the samples pay for
  // it as they would for a split: from shapes forward (mirror and rising towards grazing),
  // towards the normal and retro-reflective, against what c's lobes leave, refined with them; kept
  // where the cluster's cost falls by split_gain, the new lobe is unlike each of the others
  // (min_lobe_contrast), apart from each by split_significance standard deviations, and not at
  // the exponent's bound. Returns whether c took it.
  bool add_lobe(const std::vector<std::size_t>& texels, ClusterFit& c) const {
    if (static_cast<int>(c.lobes.size()) >= o_.max_lobes || c.lost) return false;
    static constexpr double kRatios[] = {1.0, 1.5, 0.0, -1.0};
    // The cluster's diffuse and lobes against the same with one more, each refined by Ceres
    // (c's from where it stands, in a step or two): most candidates fail here, before the
    // texels' weights are fitted.
    ClusterFit now = c, more = c;
    const double cost_now = fit_diffuse_lobe(texels, now);
    if (!(fit_shapes(texels, kRatios, c.lobes, 1, more) < (1.0 - o_.split_gain) * cost_now)) return false;
    fit_cluster(texels, more, false);
    // (A refit that lost the highlight starts again cold, from one lobe: not one more.)
    if (more.lobes.size() != c.lobes.size() + 1 || more.lost || degenerate(more) ||
        !(more.cost < (1.0 - o_.split_gain) * c.cost))
      return false;
    const std::size_t L = more.lobes.size(), added = L - 1;
    for (std::size_t j = 0; j < added; ++j)
      if (lobe_contrast(more.lobes[added], more.lobes[j]) < o_.min_lobe_contrast) return false;
    if (o_.split_significance > 0) {
      ClusterFit joint = more;
      Eigen::MatrixXd cov;
      fit_diffuse_lobe(texels, joint, &cov);
      if (!cov.allFinite() || cov.isZero()) return false;
      const Eigen::Index a = 3 * static_cast<Eigen::Index>(added);
      for (std::size_t j = 0; j < added; ++j) {
        const Eigen::Index b = 3 * static_cast<Eigen::Index>(j);
        const Lobe &x = joint.lobes[added], &y = joint.lobes[j];
        const Eigen::Vector3d d(x.c_xy - y.c_xy, x.c_z - y.c_z, x.n - y.n);
        const Eigen::Matrix3d s =
            cov.block<3, 3>(a, a) + cov.block<3, 3>(b, b) - cov.block<3, 3>(a, b) - cov.block<3, 3>(b, a);
        if (!(d.dot(s.ldlt().solve(d)) >= o_.split_significance * o_.split_significance)) return false;
      }
    }
    c = more;
    return true;
  }

  // A cluster fitted to its texels (sorted): diffuse and lobes (cold: one lobe from the shapes of
  // fit_cold; else from its lobes, and cold too where they lost the highlight), then each texel's
  // own diffuse and weight, the lobes again against those, the weights normalised to a median of 1.
  double fit_cluster(const std::vector<std::size_t>& texels, ClusterFit& c, bool cold) const {
    if (cold) {
      fit_cold(texels, c);
    } else {
      const double warm_cost = fit_diffuse_lobe(texels, c);
      if (lost_highlight(texels, c)) {
        ClusterFit fresh = c;
        if (fit_cold(texels, fresh) < warm_cost) c = fresh;
      }
    }
    std::vector<std::vector<double>> rho(texels.size());
    std::vector<double> t(texels.size());
    for (std::size_t j = 0; j < texels.size(); ++j) texel_fit(texels[j], c.lobes, rho[j], t[j]);
    fit_lobe(texels, rho, t, c.lobes);
    std::vector<double> positive;
    for (std::size_t j = 0; j < texels.size(); ++j) {
      texel_fit(texels[j], c.lobes, rho[j], t[j]);
      if (t[j] > 0) positive.push_back(t[j]);
    }
    if (!positive.empty()) {
      std::nth_element(positive.begin(), positive.begin() + positive.size() / 2, positive.end());
      const double m = positive[positive.size() / 2];
      for (Lobe& l : c.lobes) {
        const double k = std::pow(m, 1.0 / l.n);
        l.c_xy *= k;
        l.c_z *= k;
      }
    }
    c.cost = 0;
    for (std::size_t j = 0; j < texels.size(); ++j) c.cost += texel_fit(texels[j], c.lobes, rho[j], t[j]);
    c.texels = texels.size();
    c.lost = lost_highlight(texels, c);
    return c.cost;
  }

 private:
  std::span<const Sample> samples_;
  int channels_;
  FitOptions o_;
  std::vector<std::size_t> begin_, order_;
};

double squared_distance(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += (a[i] - b[i]) * (a[i] - b[i]);
  return s;
}

// k-means on points of equal dimension, seeded k-means++ start, deterministic.
std::vector<int> kmeans(const std::vector<std::vector<double>>& x, int k, std::uint64_t seed) {
  const std::size_t n = x.size();
  std::vector<int> label(n, 0);
  if (n == 0 || k <= 1) return label;
  std::mt19937_64 rng(seed);
  auto unit = [&] { return static_cast<double>(rng() >> 11) * 0x1.0p-53; };
  std::vector<std::vector<double>> centre{x[static_cast<std::size_t>(unit() * n) % n]};
  std::vector<double> dist(n);
  while (static_cast<int>(centre.size()) < k) {
    double total = 0;
    for (std::size_t i = 0; i < n; ++i) {
      dist[i] = std::numeric_limits<double>::infinity();
      for (const auto& c : centre) dist[i] = std::min(dist[i], squared_distance(x[i], c));
      total += dist[i];
    }
    if (!(total > 0)) break;  // fewer distinct points than k
    double r = unit() * total;
    std::size_t pick = 0;
    for (; pick + 1 < n && r >= dist[pick]; ++pick) r -= dist[pick];
    centre.push_back(x[pick]);
  }
  for (int iter = 0; iter < 50; ++iter) {
    bool changed = false;
    for (std::size_t i = 0; i < n; ++i) {
      int best = 0;
      for (std::size_t c = 1; c < centre.size(); ++c)
        if (squared_distance(x[i], centre[c]) < squared_distance(x[i], centre[best])) best = static_cast<int>(c);
      changed = changed || best != label[i];
      label[i] = best;
    }
    if (!changed && iter > 0) break;
    for (std::size_t c = 0; c < centre.size(); ++c) {
      std::vector<double> sum(x[0].size(), 0.0);
      int m = 0;
      for (std::size_t i = 0; i < n; ++i)
        if (label[i] == static_cast<int>(c)) {
          for (std::size_t d = 0; d < sum.size(); ++d) sum[d] += x[i][d];
          ++m;
        }
      if (m > 0)
        for (auto& v : sum) v /= m;
      if (m > 0) centre[c] = sum;
    }
  }
  return label;
}

// k-means labels with centres of like colour made one, and groups of fewer than `least` texels
// (mixed texels along a border, mostly) joined to the nearest larger one, or all to the largest
// where none is; renumbered from 0: as many clusters as the colours tell apart and enough texels
// can fit a lobe to.
template <typename Alike>
std::vector<int> distinct_colours(std::vector<int> label, const std::vector<std::vector<double>>& x, const Alike& alike,
                                  int least) {
  if (label.empty()) return label;
  const auto k = static_cast<std::size_t>(*std::max_element(label.begin(), label.end()) + 1);
  std::vector<std::vector<double>> mean(k, std::vector<double>(x[0].size(), 0.0));
  std::vector<int> count(k, 0);
  for (std::size_t i = 0; i < x.size(); ++i) {
    const auto c = static_cast<std::size_t>(label[i]);
    for (std::size_t d = 0; d < x[i].size(); ++d) mean[c][d] += x[i][d];
    ++count[c];
  }
  for (std::size_t c = 0; c < k; ++c)
    for (double& v : mean[c]) v /= std::max(1, count[c]);
  // group[c]: the first centre of c's colour, which stands for them all.
  std::vector<std::size_t> group(k);
  std::iota(group.begin(), group.end(), std::size_t{0});
  for (std::size_t a = 0; a < k; ++a)
    for (std::size_t b = 0; b < a; ++b)
      if (count[b] > 0 && group[b] == b && alike(mean[a], mean[b])) {
        group[a] = b;
        break;
      }
  std::vector<int> size(k, 0);
  for (std::size_t c = 0; c < k; ++c) size[group[c]] += count[c];
  const std::size_t largest = static_cast<std::size_t>(std::max_element(size.begin(), size.end()) - size.begin());
  for (std::size_t c = 0; c < k; ++c) {
    if (group[c] != c || size[c] >= least) continue;
    std::size_t nearest = largest;
    for (std::size_t g = 0; g < k; ++g)
      if (group[g] == g && size[g] >= least &&
          squared_distance(mean[c], mean[g]) < squared_distance(mean[c], mean[nearest]))
        nearest = g;
    for (std::size_t& g : group)
      if (g == c) g = nearest;
  }
  std::vector<int> renumber(k, -1);
  int next = 0;
  for (int& l : label) {
    int& r = renumber[group[static_cast<std::size_t>(l)]];
    if (r < 0) r = next++;
    l = r;
  }
  return label;
}

// The texels with enough samples, grouped into clusters that share one lobe (as Lensch et al.'s
// reconstruction does): started from the warm fit's clusters or by k-means on the diffuse colour,
// the worst cluster split while its samples pay for two lobes, clusters merged where one lobe
// fits both, texels reassigned in rounds; then each texel's own diffuse colour and lobe weight.
class Clustering {
 public:
  Clustering(const Fitter& fitter, std::vector<std::size_t> fitted, int channels, const FitOptions& options)
      : fitter_(fitter), o_(options), channels_(channels), fitted_(std::move(fitted)), label_(fitted_.size(), 0) {
    // Each texel's diffuse colour: the clustering starts from it, and it places a texel that was
    // never seen near its highlight (any lobe fits that one).
    colour_.resize(fitted_.size());
    for (std::size_t j = 0; j < fitted_.size(); ++j) colour_[j] = fitter_.median_colour(fitted_[j]);
  }

  // The warm fit's clusters (null: none), new ones for colours they lack, each fitted.
  void start(const SvbrdfFit* warm) {
    const bool cold = !warm || warm->clusters.empty();
    // Texels whose colour no warm cluster has (a part of the object seen for the first time), or
    // every texel of a cold fit: k-means on their colours starts new clusters, fitted cold.
    std::vector<std::size_t> fresh;
    if (!cold) clusters_ = warm->clusters;
    for (ClusterFit& k : clusters_)
      if (static_cast<int>(k.lobes.size()) > o_.max_lobes) k.lobes.resize(static_cast<std::size_t>(o_.max_lobes));
    // Room for new clusters within max_clusters; without it, the new colours join the nearest.
    const int room = o_.max_clusters - static_cast<int>(clusters_.size());
    for (std::size_t j = 0; j < fitted_.size() && room > 0; ++j)
      if (std::none_of(clusters_.begin(), clusters_.end(),
                       [&](const ClusterFit& k) { return alike(colour_[j], k.diffuse); }))
        fresh.push_back(j);
    // Too few to fit a lobe to: the warm clusters take them.
    if (!cold && static_cast<int>(fresh.size()) < o_.min_cluster_texels) fresh.clear();
    const std::size_t first_fresh = clusters_.size();
    if (!fresh.empty()) {
      std::vector<std::vector<double>> x;
      for (auto j : fresh) x.push_back(colour_[j]);
      const auto l = distinct_colours(
          kmeans(x, std::min({o_.initial_clusters, room, static_cast<int>(x.size())}), o_.seed), x,
          [this](const auto& a, const auto& b) { return alike(a, b); }, o_.min_cluster_texels);
      for (std::size_t m = 0; m < fresh.size(); ++m) label_[fresh[m]] = static_cast<int>(first_fresh) + l[m];
      clusters_.resize(first_fresh + static_cast<std::size_t>(*std::max_element(l.begin(), l.end()) + 1));
    }
    if (first_fresh > 0) {
      // The others to the warm cluster that fits them best; then the fresh clusters fitted cold.
      const std::vector<int> fresh_label = label_;
      const std::vector<ClusterFit> all = clusters_;
      clusters_.resize(first_fresh);
      reassign();
      clusters_ = all;
      for (auto j : fresh) label_[j] = fresh_label[j];
    }
    std::vector<bool> is_fresh(clusters_.size(), false);
    for (std::size_t k = first_fresh; k < clusters_.size(); ++k) is_fresh[k] = true;
    {
      // compact() renumbers: carry which clusters are fresh along.
      std::vector<bool> kept;
      for (std::size_t k = 0; k < clusters_.size(); ++k)
        if (std::count(label_.begin(), label_.end(), static_cast<int>(k)) > 0) kept.push_back(is_fresh[k]);
      compact();
      is_fresh = kept;
    }
    for (std::size_t k = 0; k < clusters_.size(); ++k)
      fitter_.fit_cluster(members(static_cast<int>(k)), clusters_[k], is_fresh[k]);
  }

  // Each cluster's lobes, one more while one pays (Fitter::add_lobe).
  void add_lobes() {
    for (std::size_t k = 0; k < clusters_.size(); ++k) {
      const auto texels_of = members(static_cast<int>(k));
      while (fitter_.add_lobe(texels_of, clusters_[k])) {
      }
    }
  }

  // Splits the worst cluster along its lobes' covariance while a split pays.
  void split() {
    std::vector<bool> final_(clusters_.size(), false);
    while (static_cast<int>(clusters_.size()) < o_.max_clusters) {
      int worst = -1;
      for (std::size_t k = 0; k < clusters_.size(); ++k)
        if (!final_[k] && static_cast<int>(clusters_[k].texels) >= 2 * o_.min_cluster_texels &&
            (worst < 0 || clusters_[k].cost > clusters_[static_cast<std::size_t>(worst)].cost))
          worst = static_cast<int>(k);
      if (worst < 0) break;
      const auto texels_of = members(worst);
      ClusterFit parent = clusters_[static_cast<std::size_t>(worst)];
      Eigen::MatrixXd cov;
      fitter_.fit_diffuse_lobe(texels_of, parent, &cov);
      parent = clusters_[static_cast<std::size_t>(worst)];
      // Along the lobes' least certain direction, one standard deviation each way.
      const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
      const Eigen::Index top = cov.rows() - 1;
      Eigen::VectorXd step = eig.eigenvectors().col(top) * std::sqrt(std::max(0.0, eig.eigenvalues()[top]));
      if (!step.allFinite() || step.norm() < 1e-9) {
        step = Eigen::VectorXd::Zero(cov.rows());
        const Lobe& first = parent.lobes.front();
        step.head<3>() = Eigen::Vector3d(0.1 * first.c_xy, 0.1 * first.c_z, 0.3 * first.n);
      }
      ClusterFit a = parent, b = parent;
      for (std::size_t j = 0; j < parent.lobes.size(); ++j) {
        const Lobe& l = parent.lobes[j];
        const Eigen::Vector3d d = step.segment<3>(3 * static_cast<Eigen::Index>(j));
        a.lobes[j] = {l.c_xy + d[0], l.c_z + d[1], std::clamp(l.n + d[2], 1.0, o_.max_exponent)};
        b.lobes[j] = {l.c_xy - d[0], l.c_z - d[1], std::clamp(l.n - d[2], 1.0, o_.max_exponent)};
      }
      std::vector<std::size_t> in_a, in_b;
      std::vector<double> rho;
      double t;
      for (auto i : texels_of)
        (fitter_.texel_fit(i, a.lobes, rho, t) <= fitter_.texel_fit(i, b.lobes, rho, t) ? in_a : in_b).push_back(i);
      if (static_cast<int>(std::min(in_a.size(), in_b.size())) < o_.min_cluster_texels) {
        final_[static_cast<std::size_t>(worst)] = true;
        continue;
      }
      const double cost = fitter_.fit_cluster(in_a, a, false) + fitter_.fit_cluster(in_b, b, false);
      // Two lobes the samples cannot tell apart (their difference within split_significance
      // standard deviations of their estimates: a weak lobe seen on few texels) are one.
      // The lobes compared are those whose covariance is taken (each child's diffuse and lobe
      // fitted together); where Ceres finds none (a lobe its samples do not determine), the two
      // cannot be told apart.
      auto significant = [&] {
        if (!(o_.split_significance > 0)) return true;
        ClusterFit ca = a, cb = b;
        Eigen::MatrixXd sa, sb;
        fitter_.fit_diffuse_lobe(in_a, ca, &sa);
        fitter_.fit_diffuse_lobe(in_b, cb, &sb);
        if (!sa.allFinite() || !sb.allFinite() || sa.isZero() || sb.isZero()) return false;
        if (sa.rows() != sb.rows()) return false;  // one refitted cold, to another count: not shown apart
        const std::vector<double> xa = lobe_block(ca.lobes), xb = lobe_block(cb.lobes);
        const Eigen::VectorXd d = Eigen::Map<const Eigen::VectorXd>(xa.data(), sa.rows()) -
                                  Eigen::Map<const Eigen::VectorXd>(xb.data(), sb.rows());
        return d.dot((sa + sb).ldlt().solve(d)) >= o_.split_significance * o_.split_significance;
      };
      if (!(cost < (1.0 - o_.split_gain) * parent.cost) || lobe_contrast(a.lobes, b.lobes) < o_.min_lobe_contrast ||
          one_material(a, b) || one_measured_material(in_a, a, in_b, b) || !significant()) {
        final_[static_cast<std::size_t>(worst)] = true;
        continue;
      }
      clusters_[static_cast<std::size_t>(worst)] = a;
      clusters_.push_back(b);
      final_.push_back(false);
      final_[static_cast<std::size_t>(worst)] = false;
      for (std::size_t j = 0; j < fitted_.size(); ++j)
        if (label_[j] == worst && std::binary_search(in_b.begin(), in_b.end(), fitted_[j]))
          label_[j] = static_cast<int>(clusters_.size() - 1);
      ++splits_;
    }
  }

  // Two clusters become one where a single lobe fits both within split_gain (the split's test,
  // undone), whatever their colours (each texel keeps its own diffuse): texels that never saw
  // their highlight fit a lobe of 0 as well as any and would render matte from every other
  // direction, clusters of one material split by noise fit their peaks apart, and a few texels
  // that straddle a border, of a colour of their own, fit a lobe of their own to what no view
  // measured. Candidates by how well one's lobe fits the other's texels. A split just made can
  // be undone only by a joint lobe better than its parent's, which the split had refined.
  void merge() {
    for (;;) {
      // Pairs of one material first (they merge whatever the cost), then the best-scored 3 others.
      std::vector<std::tuple<bool, double, int, int>> pairs;
      std::vector<double> rho;
      double t;
      std::size_t one_material_pairs = 0;
      // excess[a][b]: what a's texels cost under b's lobe beyond a's own cost, in parts of the
      // two clusters' cost.
      const std::size_t n = clusters_.size();
      std::vector<std::vector<double>> excess(n, std::vector<double>(n, 0.0));
      for (std::size_t a = 0; a < n; ++a) {
        const auto texels_of = members(static_cast<int>(a));
        for (std::size_t b = 0; b < n; ++b) {
          if (a == b) continue;
          double cost = 0;
          for (auto i : texels_of) cost += fitter_.texel_fit(i, clusters_[b].lobes, rho, t);
          excess[a][b] = (cost - clusters_[a].cost) / std::max(clusters_[a].cost + clusters_[b].cost, 1e-300);
        }
      }
      for (std::size_t a = 0; a < n; ++a)
        for (std::size_t b = 0; b < n; ++b) {
          if (a == b) continue;
          const bool distinct = !one_material(clusters_[a], clusters_[b]) &&
                                !one_measured_material(members(static_cast<int>(a)), clusters_[a],
                                                       members(static_cast<int>(b)), clusters_[b]);
          // Were each cluster's cost quadratic about its lobe, one lobe for both would cost at
          // least e f / (e + f) more than the two apart: distinct pairs beyond twice the
          // merge's margin are not refitted.
          const double e = excess[a][b], f = excess[b][a];
          if (distinct && e > 0 && f > 0 && e * f / (e + f) > 2 * o_.split_gain) continue;
          one_material_pairs += !distinct;
          pairs.emplace_back(distinct, e, static_cast<int>(a), static_cast<int>(b));
        }
      std::sort(pairs.begin(), pairs.end());
      bool merged = false;
      for (std::size_t k = 0; k < std::min<std::size_t>(pairs.size(), one_material_pairs + 3) && !merged; ++k) {
        const auto [distinct, score, from, into] = pairs[k];
        std::vector<std::size_t> both = members(from), other = members(into);
        both.insert(both.end(), other.begin(), other.end());
        std::sort(both.begin(), both.end());
        ClusterFit joint = clusters_[static_cast<std::size_t>(into)];
        const double cost = fitter_.fit_cluster(both, joint, false);
        if (distinct && !(cost <= (1.0 + o_.split_gain) * (clusters_[static_cast<std::size_t>(from)].cost +
                                                           clusters_[static_cast<std::size_t>(into)].cost)))
          continue;
        clusters_[static_cast<std::size_t>(into)] = joint;
        for (int& l : label_)
          if (l == from) l = into;
        compact();
        ++merges_;
        merged = true;
      }
      if (!merged) return;
    }
  }

  // A cluster whose lobe lost the samples' highlight is a failed fit, not a material: where the
  // other clusters fit its texels (their samples and colours) within split_gain of what it does,
  // or its exponent is at the bound, its texels go to the ones that fit each best, which are
  // fitted again. (A few texels along a border fitted a lobe at N = 500 with c_z above 1, a peak
  // of 10^20 in directions none of their samples saw; sixteen of paint's, a retro-reflective lobe
  // at N = 1 beside paint's own.) One that holds what no other cluster does (two materials in
  // one, where max_clusters allows no more) stays, flagged.
  void drop_lost() {
    std::vector<double> rho;
    double t;
    for (bool dropped = true; dropped;) {
      dropped = false;
      for (std::size_t k = 0; k < clusters_.size() && !dropped; ++k) {
        const ClusterFit& lost = clusters_[k];
        if (!lost.lost || clusters_.size() < 2) continue;
        double own = 0, elsewhere = 0;
        std::vector<std::pair<std::size_t, int>> moves;
        for (std::size_t j = 0; j < fitted_.size(); ++j) {
          if (label_[j] != static_cast<int>(k)) continue;
          own += fitter_.texel_fit(fitted_[j], lost.lobes, rho, t) + colour_cost(j, lost);
          double best = std::numeric_limits<double>::infinity();
          int into = -1;
          for (std::size_t o = 0; o < clusters_.size(); ++o) {
            if (o == k || clusters_[o].lost) continue;
            const double cost =
                fitter_.texel_fit(fitted_[j], clusters_[o].lobes, rho, t) + colour_cost(j, clusters_[o]);
            if (cost < best) {
              best = cost;
              into = static_cast<int>(o);
            }
          }
          if (into < 0) break;
          elsewhere += best;
          moves.emplace_back(j, into);
        }
        if (moves.empty() || (!fitter_.degenerate(lost) && !(elsewhere <= (1.0 + o_.split_gain) * own))) continue;
        std::vector<int> touched;
        for (const auto& [j, into] : moves) {
          label_[j] = into;
          touched.push_back(into);
        }
        std::sort(touched.begin(), touched.end());
        touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
        for (int o : touched) fitter_.fit_cluster(members(o), clusters_[static_cast<std::size_t>(o)], false);
        compact();
        ++dropped_;
        dropped = true;
      }
    }
  }

  // Rounds of reassignment, refit and merge.
  void refine() {
    for (int round = 0; round < o_.rounds; ++round) {
      reassign();
      compact();
      for (std::size_t k = 0; k < clusters_.size(); ++k)
        fitter_.fit_cluster(members(static_cast<int>(k)), clusters_[k], false);
      merge();
    }
  }

  // The clusters, and each texel's cluster, diffuse colour and lobe weight, into `out`.
  void write(SvbrdfFit& out) {
    // Each texel: its own diffuse colour and lobe weight on its cluster's lobe.
    double cost = 0;
    std::size_t terms = 0;
    std::vector<double> rho;
    for (std::size_t j = 0; j < fitted_.size(); ++j) {
      const std::size_t i = fitted_[j];
      double t = 0;
      cost += fitter_.texel_fit(i, clusters_[static_cast<std::size_t>(label_[j])].lobes, rho, t);
      terms += fitter_.count(i) * channels_;
      out.cluster[i] = label_[j];
      for (int c = 0; c < channels_; ++c) out.diffuse[i * channels_ + c] = static_cast<float>(rho[c]);
      out.scale[i] = static_cast<float>(t);
    }
    for (std::size_t k = 0; k < clusters_.size(); ++k)
      clusters_[k].texels = static_cast<std::size_t>(std::count(label_.begin(), label_.end(), static_cast<int>(k)));
    out.clusters = std::move(clusters_);
    out.rms = std::sqrt(cost / std::max<std::size_t>(1, terms));
    out.splits = splits_;
    out.merges = merges_;
    out.dropped = dropped_;
  }

 private:
  // Colours the fit cannot tell apart: within colour_tolerance (relative) on every channel.
  bool alike(const std::vector<double>& a, const std::vector<double>& b) const {
    for (int c = 0; c < channels_; ++c)
      if (std::abs(a[c] - b[c]) > o_.colour_tolerance * std::max(a[c], b[c]) + 10 * o_.absolute_noise) return false;
    return true;
  }

  // Two clusters the fit cannot tell apart: colours alike, and lobes alike or the whole BRDFs
  // (a weak lobe on a bright diffuse, whose shape no sample pins down).
  // Or colours alike and BRDFs alike wherever both clusters were measured (a model that cannot
  // hold the material fits its parts apart, each to the directions its texels were seen from).
  bool one_measured_material(const std::vector<std::size_t>& ta, const ClusterFit& a,
                             const std::vector<std::size_t>& tb, const ClusterFit& b) const {
    return alike(a.diffuse, b.diffuse) && fitter_.measured_contrast(ta, a, tb, b) < o_.min_brdf_contrast;
  }

  bool one_material(const ClusterFit& a, const ClusterFit& b) const {
    return alike(a.diffuse, b.diffuse) &&
           (lobe_contrast(a.lobes, b.lobes) < o_.min_lobe_contrast || brdf_contrast(a, b) < o_.min_brdf_contrast);
  }

  std::vector<std::size_t> members(int k) const {
    std::vector<std::size_t> m;
    for (std::size_t j = 0; j < fitted_.size(); ++j)
      if (label_[j] == k) m.push_back(fitted_[j]);
    return m;
  }

  // What a texel's colour costs in cluster k.
  double colour_cost(std::size_t j, const ClusterFit& k) const {
    double d = 0;
    for (int c = 0; c < channels_; ++c) {
      const double sigma = o_.colour_tolerance * k.diffuse[c] + 10 * o_.absolute_noise;
      d += std::pow((colour_[j][c] - k.diffuse[c]) / sigma, 2);
    }
    return o_.colour_prior * d;
  }

  // Each texel to the cluster that fits it best.
  void reassign() {
    std::vector<double> rho;
    double t;
    for (std::size_t j = 0; j < fitted_.size(); ++j) {
      double best = std::numeric_limits<double>::infinity();
      for (std::size_t k = 0; k < clusters_.size(); ++k) {
        const double cost = fitter_.texel_fit(fitted_[j], clusters_[k].lobes, rho, t) + colour_cost(j, clusters_[k]);
        if (cost < best) {
          best = cost;
          label_[j] = static_cast<int>(k);
        }
      }
    }
  }

  // Drops clusters left without texels, renumbering the labels.
  void compact() {
    std::vector<int> renumber(clusters_.size(), -1);
    std::vector<ClusterFit> kept;
    for (std::size_t k = 0; k < clusters_.size(); ++k)
      if (std::count(label_.begin(), label_.end(), static_cast<int>(k)) > 0) {
        renumber[k] = static_cast<int>(kept.size());
        kept.push_back(clusters_[k]);
      }
    for (int& l : label_) l = renumber[static_cast<std::size_t>(l)];
    clusters_ = std::move(kept);
  }

  const Fitter& fitter_;
  const FitOptions& o_;
  const int channels_;
  const std::vector<std::size_t> fitted_;    // the texels fitted, ascending
  std::vector<std::vector<double>> colour_;  // per fitted texel, its median colour
  std::vector<int> label_;                   // per fitted texel, its cluster
  std::vector<ClusterFit> clusters_;
  int splits_ = 0, merges_ = 0, dropped_ = 0;
};

// Texels with samples too few to fit alone: each its diffuse colour under the lobe of the
// cluster that fits its samples and colour best. Not a cluster whose lobe lost its highlight: at
// weight 1 a lobe no sample holds would put its peak where these texels' samples never looked.
void fit_through_clusters(const Fitter& fitter, SvbrdfFit& out) {
  std::vector<double> rho, best_rho;
  for (std::size_t i = 0; i < out.texels(); ++i) {
    if (out.cluster[i] >= 0 || fitter.count(i) == 0) continue;
    double best = std::numeric_limits<double>::infinity();
    int into = -1;
    for (std::size_t k = 0; k < out.clusters.size(); ++k) {
      if (out.clusters[k].lost) continue;
      const double cost = fitter.texel_diffuse(i, out.clusters[k].lobes, out.clusters[k].diffuse, rho);
      if (cost < best) {
        best = cost;
        into = static_cast<int>(k);
        best_rho = rho;
      }
    }
    if (into < 0) return;  // no cluster to fit through
    out.cluster[i] = into;
    out.how[i] = TexelFit::cluster;
    out.scale[i] = 1.0f;
    for (int c = 0; c < out.channels; ++c) out.diffuse[i * out.channels + c] = static_cast<float>(best_rho[c]);
  }
}

}  // namespace

SvbrdfFit fit_svbrdf(std::span<const Sample> samples, std::size_t texels, int channels, const FitOptions& options,
                     const SvbrdfFit* warm) {
  quiet_ceres();
  if (auto why = options.validate(); !why.empty()) throw std::invalid_argument("fit options: " + why);
  if (channels != 1 && channels != 3) throw std::invalid_argument("the fit takes 1 or 3 channels");
  for (const Sample& s : samples) {
    if (s.texel >= texels)
      throw std::invalid_argument("a sample of texel " + std::to_string(s.texel) + " lies beyond the atlas's " +
                                  std::to_string(texels));
    bool finite = std::isfinite(s.weight) && s.weight >= 0;
    for (int c = 0; c < 3; ++c)
      finite = finite && std::isfinite(s.value[c]) && std::isfinite(s.wi[c]) && std::isfinite(s.wo[c]);
    if (!finite) throw std::invalid_argument("a sample of texel " + std::to_string(s.texel) + " is not finite");
  }
  if (warm && (warm->texels() != texels || warm->channels != channels)) warm = nullptr;
  const Fitter fitter(samples, texels, channels, options);

  std::vector<std::size_t> fitted;
  for (std::size_t i = 0; i < texels; ++i)
    if (fitter.count(i) >= static_cast<std::size_t>(options.min_samples)) fitted.push_back(i);

  SvbrdfFit out;
  out.channels = channels;
  out.cluster.assign(texels, -1);
  out.how.assign(texels, TexelFit::none);
  out.diffuse.assign(texels * channels, 0.0f);
  out.scale.assign(texels, 0.0f);
  out.samples.resize(texels);
  for (std::size_t i = 0; i < texels; ++i) out.samples[i] = static_cast<int>(fitter.count(i));
  if (fitted.empty()) return out;

  Clustering clustering(fitter, std::move(fitted), channels, options);
  clustering.start(warm);
  clustering.add_lobes();
  clustering.split();
  clustering.merge();
  clustering.refine();
  clustering.drop_lost();
  clustering.write(out);
  for (std::size_t i = 0; i < texels; ++i)
    if (out.cluster[i] >= 0) out.how[i] = TexelFit::own;
  if (options.through_clusters) fit_through_clusters(fitter, out);
  return out;
}

}  // namespace gonio::fit
