#include "gonio/sim/merl.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <numbers>
#include <stdexcept>

#include <Eigen/Geometry>

namespace gonio::sim {

namespace {
constexpr double kPi = std::numbers::pi;
constexpr std::size_t kHeader = 12, kFileSize = kHeader + 3 * MerlTable::kEntries * sizeof(double);

// The file is little-endian whatever the machine.
std::uint64_t little_endian(const unsigned char* p, int bytes) {
  std::uint64_t v = 0;
  for (int b = bytes - 1; b >= 0; --b) v = (v << 8) | p[b];
  return v;
}
void put_little_endian(std::uint64_t v, int bytes, std::vector<char>& out) {
  for (int b = 0; b < bytes; ++b) out.push_back(static_cast<char>((v >> (8 * b)) & 0xff));
}

Eigen::Vector3d rotate_y(const Eigen::Vector3d& v, double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  return {c * v.x() + s * v.z(), v.y(), -s * v.x() + c * v.z()};
}
Eigen::Vector3d rotate_z(const Eigen::Vector3d& v, double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  return {c * v.x() - s * v.y(), s * v.x() + c * v.y(), v.z()};
}
}  // namespace

MerlTable MerlTable::read(const std::filesystem::path& file) {
  const std::string name = "MERL file '" + file.string() + "'";
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read the " + name);
  const std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (bytes.size() < kHeader) throw std::runtime_error(name + " ends before its dimensions");
  int dims[3];
  for (int d = 0; d < 3; ++d) dims[d] = static_cast<std::int32_t>(little_endian(&bytes[4 * d], 4));
  if (dims[0] != kThetaH || dims[1] != kThetaD || dims[2] != kPhiD)
    throw std::runtime_error(name + " has dimensions " + std::to_string(dims[0]) + " x " + std::to_string(dims[1]) +
                             " x " + std::to_string(dims[2]) + ", not MERL's 90 x 90 x 180");
  if (bytes.size() != kFileSize)
    throw std::runtime_error(name + " holds " + std::to_string(bytes.size()) + " bytes, not the " +
                             std::to_string(kFileSize) + " of 90 x 90 x 180 x 3 doubles and their dimensions");
  MerlTable t;
  t.values_.resize(3 * kEntries);
  for (std::size_t e = 0; e < t.values_.size(); ++e) {
    const double v = std::bit_cast<double>(little_endian(&bytes[kHeader + 8 * e], 8));
    if (!std::isfinite(v)) {
      const char* channel[] = {"red", "green", "blue"};
      throw std::runtime_error(name + " holds " + (std::isnan(v) ? "NaN" : "an infinite value") + " at " +
                               channel[e / kEntries] + " entry " + std::to_string(e % kEntries));
    }
    t.values_[e] = v;
  }
  return t;
}

MerlTable MerlTable::tabulate(const Brdf& brdf) {
  MerlTable t;
  t.values_.resize(3 * kEntries);
  for (int i = 0; i < kThetaH; ++i)
    for (int j = 0; j < kThetaD; ++j)
      for (int k = 0; k < kPhiD; ++k) {
        const auto [wi, wo] = directions(node(i, j, k));
        // A node below the surface is no direction a measurement has: missing, as in MERL's files.
        const bool below = wi.z() <= 0 || wo.z() <= 0;
        const Rgb f = brdf.value(wi, wo);
        for (int c = 0; c < 3; ++c) t.values_[c * kEntries + index(i, j, k)] = below ? -1.0 : f[c] / kScale[c];
      }
  return t;
}

void MerlTable::write(const std::filesystem::path& file) const {
  std::vector<char> out;
  out.reserve(kFileSize);
  for (int d : {kThetaH, kThetaD, kPhiD}) put_little_endian(static_cast<std::uint32_t>(d), 4, out);
  for (double v : values_) put_little_endian(std::bit_cast<std::uint64_t>(v), 8, out);
  std::ofstream o(file, std::ios::binary);
  o.write(out.data(), static_cast<std::streamsize>(out.size()));
  if (!o.good()) throw std::runtime_error("cannot write the MERL file '" + file.string() + "'");
}

MerlTable::HalfDiff MerlTable::half_diff(const Eigen::Vector3d& wi, const Eigen::Vector3d& wo) {
  const Eigen::Vector3d h = (wi + wo).normalized();
  const double theta_h = std::acos(std::clamp(h.z(), -1.0, 1.0)), phi_h = std::atan2(h.y(), h.x());
  const Eigen::Vector3d d = rotate_y(rotate_z(wi, -phi_h), -theta_h);
  return {theta_h, std::acos(std::clamp(d.z(), -1.0, 1.0)), std::atan2(d.y(), d.x())};
}

std::pair<Eigen::Vector3d, Eigen::Vector3d> MerlTable::directions(const HalfDiff& a) {
  const Eigen::Vector3d h(std::sin(a.theta_h), 0.0, std::cos(a.theta_h));
  const Eigen::Vector3d d(std::sin(a.theta_d) * std::cos(a.phi_d), std::sin(a.theta_d) * std::sin(a.phi_d),
                          std::cos(a.theta_d));
  const Eigen::Vector3d wi = rotate_y(d, a.theta_h);
  return {wi, 2.0 * wi.dot(h) * h - wi};
}

MerlTable::HalfDiff MerlTable::node(int i, int j, int k) {
  const double u = static_cast<double>(i) / kThetaH;
  return {u * u * kPi / 2, static_cast<double>(j) / kThetaD * kPi / 2, static_cast<double>(k) / kPhiD * kPi};
}

Rgb MerlTable::lookup(const HalfDiff& a, Lookup how) const {
  // Continuous indices; phi_d folded into [0, pi) by reciprocity, and periodic there.
  const double u = std::sqrt(std::clamp(a.theta_h, 0.0, kPi / 2) / (kPi / 2)) * kThetaH;
  const double v = std::clamp(a.theta_d, 0.0, kPi / 2) / (kPi / 2) * kThetaD;
  double phi = std::fmod(a.phi_d, kPi);
  if (phi < 0) phi += kPi;
  const double w = phi / kPi * kPhiD;

  const int i0 = std::clamp(static_cast<int>(std::floor(u)), 0, kThetaH - 2);
  const int j0 = std::clamp(static_cast<int>(std::floor(v)), 0, kThetaD - 2);
  const double w_floor = std::floor(w);
  const int k0 = static_cast<int>(w_floor) % kPhiD;  // w may round up to kPhiD itself: that is 0
  const double fu = std::clamp(u - i0, 0.0, 1.0), fv = std::clamp(v - j0, 0.0, 1.0), fw = w - w_floor;
  Rgb f{};
  for (int c = 0; c < 3; ++c) {
    if (how == Lookup::nearest) {
      const double s = stored(c, fu < 0.5 ? i0 : i0 + 1, fv < 0.5 ? j0 : j0 + 1, fw < 0.5 ? k0 : (k0 + 1) % kPhiD);
      if (s >= 0) {
        f[c] = s * kScale[c];
        continue;
      }
    }
    double sum = 0, weight = 0, plain = 0;
    int valid = 0;
    for (int corner = 0; corner < 8; ++corner) {
      const int di = corner & 1, dj = (corner >> 1) & 1, dk = (corner >> 2) & 1;
      const double s = stored(c, i0 + di, j0 + dj, (k0 + dk) % kPhiD);
      if (s < 0) continue;  // missing
      const double wgt = (di ? fu : 1 - fu) * (dj ? fv : 1 - fv) * (dk ? fw : 1 - fw);
      sum += wgt * s;
      weight += wgt;
      plain += s;
      ++valid;
    }
    // Where the weight lies on missing corners alone (at a missing node), the others' mean.
    f[c] = (weight > 1e-12 ? sum / weight : valid ? plain / valid : 0.0) * kScale[c];
  }
  return f;
}

std::size_t MerlTable::missing() const {
  return static_cast<std::size_t>(std::count_if(values_.begin(), values_.end(), [](double v) { return v < 0; }));
}

TabulatedBrdf::TabulatedBrdf(std::shared_ptr<const MerlTable> table, MerlTable::Lookup lookup)
    : table_(std::move(table)), lookup_(lookup) {}

Rgb TabulatedBrdf::value(const Eigen::Vector3d& wi, const Eigen::Vector3d& wo) const {
  if (wi.z() <= 0 || wo.z() <= 0) return {0, 0, 0};
  return table_->lookup(MerlTable::half_diff(wi, wo), lookup_);
}

}  // namespace gonio::sim
