#include "gonio/sim/reflectance.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>
#include <sstream>
#include <stdexcept>

namespace gonio::sim {

namespace {
constexpr double kPi = std::numbers::pi;

bool grey(const Rgb& v) {
  return v[0] == v[1] && v[1] == v[2];
}
[[noreturn]] void refuse(const std::string& what, int channel, double value, const std::string& rule) {
  std::ostringstream s;
  s << what;
  if (channel >= 0) s << "[" << channel << "]";
  s << " " << value << " " << rule;
  throw std::invalid_argument(s.str());
}
void check_range(const std::string& what, const Rgb& v, double lo, double hi, const std::string& rule) {
  for (int c = 0; c < 3; ++c)
    if (!std::isfinite(v[c]) || v[c] < lo || v[c] > hi) refuse(what, c, v[c], rule);
}
}  // namespace

LafortuneBrdf::LafortuneBrdf(Rgb diffuse, std::vector<LafortuneLobe> lobes)
    : diffuse_(diffuse), lobes_(std::move(lobes)) {
  if (lobes_.size() > kMaxLobes)
    throw std::invalid_argument("a Lafortune material has at most 3 lobes, not " + std::to_string(lobes_.size()));
  check_range("diffuse", diffuse_, 0.0, 1.0, "must lie in [0, 1]");
  for (std::size_t l = 0; l < lobes_.size(); ++l) {
    const std::string at = "lobes[" + std::to_string(l) + "].";
    const LafortuneLobe& b = lobes_[l];
    check_range(at + "cx", b.cx, -1e3, 1e3, "must lie in [-1000, 1000]");
    check_range(at + "cy", b.cy, -1e3, 1e3, "must lie in [-1000, 1000]");
    check_range(at + "cz", b.cz, 0.0, 1e3, "must lie in [0, 1000] (a lobe is not negative towards the normal)");
    for (int c = 0; c < 3; ++c)
      if (!(b.n[c] > 0) || b.n[c] > 10000) refuse(at + "n", c, b.n[c], "must lie in (0, 10000]");
  }
}

std::shared_ptr<const LafortuneBrdf> LafortuneBrdf::one_lobe(double rho_d, double c_xy, double c_z, double n) {
  return std::make_shared<const LafortuneBrdf>(
      Rgb{rho_d, rho_d, rho_d},
      std::vector<LafortuneLobe>{{{c_xy, c_xy, c_xy}, {c_xy, c_xy, c_xy}, {c_z, c_z, c_z}, {n, n, n}}});
}

Rgb LafortuneBrdf::value(const Eigen::Vector3d& wi, const Eigen::Vector3d& wo) const {
  if (wi.z() <= 0 || wo.z() <= 0) return {0, 0, 0};
  Rgb f = diffuse_;
  for (const LafortuneLobe& b : lobes_)
    for (int c = 0; c < 3; ++c) {
      const double base = b.cx[c] * wi.x() * wo.x() + b.cy[c] * wi.y() * wo.y() + b.cz[c] * wi.z() * wo.z();
      if (base > 0) f[c] += std::pow(base, b.n[c]);
    }
  return f;
}

bool LafortuneBrdf::coloured() const {
  if (!grey(diffuse_)) return true;
  for (const LafortuneLobe& b : lobes_)
    if (!grey(b.cx) || !grey(b.cy) || !grey(b.cz) || !grey(b.n)) return true;
  return false;
}

std::optional<std::array<double, 4>> LafortuneBrdf::one_lobe() const {
  if (lobes_.size() != 1 || coloured()) return std::nullopt;
  const LafortuneLobe& b = lobes_[0];
  if (b.cx[0] != b.cy[0]) return std::nullopt;
  return std::array<double, 4>{diffuse_[0], b.cx[0], b.cz[0], b.n[0]};
}

double fresnel(double cos_theta, double eta, double k) {
  const double c = std::clamp(cos_theta, 0.0, 1.0);
  const std::complex<double> n(eta, k);
  // Snell with a complex index: cos of the transmitted angle on the principal branch.
  const std::complex<double> cos_t = std::sqrt(1.0 - (1.0 - c * c) / (n * n));
  const std::complex<double> ds = c + n * cos_t, dp = n * c + cos_t;
  if (std::abs(ds) < 1e-300 || std::abs(dp) < 1e-300) return 1.0;  // grazing on an index of 1: all of it
  const std::complex<double> rs = (c - n * cos_t) / ds, rp = (n * c - cos_t) / dp;
  return 0.5 * (std::norm(rs) + std::norm(rp));
}

MicrofacetBrdf::MicrofacetBrdf(const Microfacet& m) : m_(m) {
  for (double a : {m.alpha_x, m.alpha_y})
    if (!(a >= 0.01 && a <= 1.0)) refuse("roughness", -1, a, "must lie in [0.01, 1]");
  if (m.conductor) {
    check_range("eta", m.eta, 1e-3, 100, "must lie in [0.001, 100]");
    check_range("k", m.k, 0.0, 100, "must lie in [0, 100]");
  } else if (!(m.ior > 1.0 && m.ior <= 10.0)) {
    refuse("ior", -1, m.ior, "must lie in (1, 10]");
  }
  check_range("albedo", m.albedo, 0.0, 1.0, "must lie in [0, 1]");
  if (!(m.sigma >= 0 && m.sigma <= kPi / 2)) refuse("sigma", -1, m.sigma, "must lie in [0, pi/2] radians");
}

Rgb MicrofacetBrdf::value(const Eigen::Vector3d& wi, const Eigen::Vector3d& wo) const {
  if (wi.z() <= 0 || wo.z() <= 0) return {0, 0, 0};
  const double ax = m_.alpha_x, ay = m_.alpha_y;
  const Eigen::Vector3d h = (wi + wo).normalized();
  // GGX: D = 1 / (pi ax ay ((hx/ax)^2 + (hy/ay)^2 + hz^2)^2).
  const double q = (h.x() / ax) * (h.x() / ax) + (h.y() / ay) * (h.y() / ay) + h.z() * h.z();
  const double D = 1.0 / (kPi * ax * ay * q * q);
  // Height-correlated Smith: G2 = 1 / (1 + Lambda(wi) + Lambda(wo)).
  auto lambda = [&](const Eigen::Vector3d& w) {
    const double t2 = (ax * ax * w.x() * w.x() + ay * ay * w.y() * w.y()) / (w.z() * w.z());
    return 0.5 * (std::sqrt(1.0 + t2) - 1.0);
  };
  const double G2 = 1.0 / (1.0 + lambda(wi) + lambda(wo));
  const double cos_d = wi.dot(h);
  const double common = D * G2 / (4.0 * wi.z() * wo.z());

  double base = 1.0 / kPi;
  if (m_.base == Microfacet::Base::oren_nayar && m_.sigma > 0) {
    const double s2 = m_.sigma * m_.sigma;
    const double A = 1.0 - 0.5 * s2 / (s2 + 0.33), B = 0.45 * s2 / (s2 + 0.09);
    const double ti = std::acos(std::min(1.0, wi.z())), to = std::acos(std::min(1.0, wo.z()));
    const double alpha = std::max(ti, to), beta = std::min(ti, to);
    // cos(phi_i - phi_o) from the projections on the tangent plane.
    const double pi_len = std::hypot(wi.x(), wi.y()), po_len = std::hypot(wo.x(), wo.y());
    const double cos_phi =
        pi_len > 1e-12 && po_len > 1e-12 ? (wi.x() * wo.x() + wi.y() * wo.y()) / (pi_len * po_len) : 0;
    base *= A + B * std::max(0.0, cos_phi) * std::sin(alpha) * std::tan(beta);
  }
  Rgb f;
  const double F_dielectric = m_.conductor ? 0.0 : fresnel(cos_d, m_.ior, 0.0);
  for (int c = 0; c < 3; ++c) {
    const double F = m_.conductor ? fresnel(cos_d, m_.eta[c], m_.k[c]) : F_dielectric;
    f[c] = m_.albedo[c] * base + common * F;
  }
  return f;
}

std::optional<Rgb> MicrofacetBrdf::diffuse_term() const {
  if (m_.base == Microfacet::Base::oren_nayar && m_.sigma > 0) return std::nullopt;
  return Rgb{m_.albedo[0] / kPi, m_.albedo[1] / kPi, m_.albedo[2] / kPi};
}

bool MicrofacetBrdf::coloured() const {
  return !grey(m_.albedo) || (m_.conductor && (!grey(m_.eta) || !grey(m_.k)));
}

}  // namespace gonio::sim
