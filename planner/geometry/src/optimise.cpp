#include "gonio/geometry/optimise.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <vector>

namespace gonio::geometry {

namespace {

double uniform(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * 0x1.0p-53;
}

}  // namespace

MinimiseResult minimise_nelder_mead(const Objective4& f, const Eigen::VectorXd& x0, double step, std::size_t budget,
                                    std::mt19937_64& rng) {
  const int n = static_cast<int>(x0.size());
  MinimiseResult best{x0, 0.0, 0};
  auto eval = [&](const Eigen::VectorXd& x) {
    ++best.evaluations;
    return f(x);
  };
  std::vector<Eigen::VectorXd> p(n + 1, x0);
  std::vector<double> v(n + 1);
  v[0] = eval(x0);
  for (int i = 1; i <= n; ++i) {
    for (int d = 0; d < n; ++d) p[i][d] += step * (2.0 * uniform(rng) - 1.0);
    v[i] = eval(p[i]);
  }
  std::vector<int> order(n + 1);
  while (best.evaluations + 2 <= budget) {
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return v[a] < v[b]; });
    const int lo = order[0], hi = order[n], second = order[n - 1];
    Eigen::VectorXd centroid = Eigen::VectorXd::Zero(n);
    for (int i = 0; i <= n; ++i)
      if (i != hi) centroid += p[i];
    centroid /= n;
    const Eigen::VectorXd reflected = centroid + (centroid - p[hi]);
    const double vr = eval(reflected);
    if (vr < v[lo]) {
      const Eigen::VectorXd expanded = centroid + 2.0 * (centroid - p[hi]);
      const double ve = eval(expanded);
      if (ve < vr) {
        p[hi] = expanded;
        v[hi] = ve;
      } else {
        p[hi] = reflected;
        v[hi] = vr;
      }
    } else if (vr < v[second]) {
      p[hi] = reflected;
      v[hi] = vr;
    } else {
      const bool outside = vr < v[hi];
      const Eigen::VectorXd contracted = outside ? Eigen::VectorXd(centroid + 0.5 * (reflected - centroid))
                                                 : Eigen::VectorXd(centroid + 0.5 * (p[hi] - centroid));
      const double vc = eval(contracted);
      if (vc < std::min(vr, v[hi])) {
        p[hi] = contracted;
        v[hi] = vc;
      } else {
        // Shrink towards the best vertex.
        for (int i = 0; i <= n && best.evaluations < budget; ++i) {
          if (i == lo) continue;
          p[i] = p[lo] + 0.5 * (p[i] - p[lo]);
          v[i] = eval(p[i]);
        }
      }
    }
    const double spread = *std::max_element(v.begin(), v.end()) - *std::min_element(v.begin(), v.end());
    if (spread <= 1e-12 * std::abs(v[lo])) break;
  }
  const int at = static_cast<int>(std::min_element(v.begin(), v.end()) - v.begin());
  best.x = p[at];
  best.value = v[at];
  return best;
}

MinimiseResult minimise_powell(const Objective4& f, const Eigen::VectorXd& x0, double step, std::size_t budget) {
  const int n = static_cast<int>(x0.size());
  MinimiseResult r{x0, 0.0, 0};
  auto eval = [&](const Eigen::VectorXd& x) {
    ++r.evaluations;
    return f(x);
  };
  r.value = eval(x0);
  std::vector<Eigen::VectorXd> dirs;
  for (int i = 0; i < n; ++i) dirs.push_back(Eigen::VectorXd::Unit(n, i));
  constexpr double kGolden = 0.6180339887498949;
  constexpr int kLineEvaluations = 8;
  // Golden-section search of t in [-step, step] along d from r.x, keeping the best seen.
  auto line = [&](const Eigen::VectorXd& d) {
    double a = -step, b = step;
    double c = b - kGolden * (b - a), e = a + kGolden * (b - a);
    double fc = eval(r.x + c * d), fe = eval(r.x + e * d);
    for (int k = 2; k < kLineEvaluations && r.evaluations < budget; ++k) {
      if (fc < fe) {
        b = e;
        e = c;
        fe = fc;
        c = b - kGolden * (b - a);
        fc = eval(r.x + c * d);
      } else {
        a = c;
        c = e;
        fc = fe;
        e = a + kGolden * (b - a);
        fe = eval(r.x + e * d);
      }
    }
    const double t = fc < fe ? c : e, ft = std::min(fc, fe);
    if (ft < r.value) {
      r.x += t * d;
      r.value = ft;
      return true;
    }
    return false;
  };
  while (r.evaluations + kLineEvaluations * (n + 1) <= budget) {
    const Eigen::VectorXd start = r.x;
    bool moved = false;
    for (const auto& d : dirs) moved = line(d) || moved;
    const Eigen::VectorXd shift = r.x - start;
    if (!moved || shift.norm() < 1e-9) break;
    // Replace the oldest direction by the cycle's net move (Powell's basic update).
    dirs.erase(dirs.begin());
    dirs.push_back(shift.normalized());
    line(dirs.back());
    step *= 0.7;
  }
  return r;
}

}  // namespace gonio::geometry
