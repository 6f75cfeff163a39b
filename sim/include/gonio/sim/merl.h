#pragma once
// Measured isotropic BRDFs in MERL's binary format (Matusik et al. 2003): three little-endian
// int32 dimensions (90, 90, 180), then the red, green and blue planes of doubles, each indexed
// by (theta_h, theta_d, phi_d) with phi_d fastest. theta_h's index is 90 sqrt(theta_h / (pi/2))
// (fine near the highlight), theta_d's 90 theta_d / (pi/2), phi_d's 180 phi_d / pi (phi_d in
// [0, pi): reciprocity folds the rest). A stored value times its channel's scale (1/1500,
// 1.15/1500, 1.66/1500) is the BRDF (1/sr); a negative one is a direction the measurement
// missed.

#include <cstddef>
#include <filesystem>
#include <memory>
#include <string_view>
#include <utility>
#include <vector>

#include "gonio/sim/reflectance.h"

namespace gonio::sim {

class MerlTable {
 public:
  static constexpr int kThetaH = 90, kThetaD = 90, kPhiD = 180;
  static constexpr std::size_t kEntries = std::size_t{kThetaH} * kThetaD * kPhiD;
  static constexpr Rgb kScale{1.0 / 1500, 1.15 / 1500, 1.66 / 1500};

  // Throws std::runtime_error naming the file: unreadable, dimensions other than MERL's, a size
  // that is not theirs, a NaN or infinite entry.
  static MerlTable read(const std::filesystem::path& file);
  // Tabulates `brdf` at the table's nodes (the directions of index (i, j, k) exactly); a node
  // with either direction below the surface is missing.
  static MerlTable tabulate(const Brdf& brdf);
  // Writes the table in MERL's format. Throws std::runtime_error naming the file.
  void write(const std::filesystem::path& file) const;

  // The half and difference angles of a pair of local directions.
  struct HalfDiff {
    double theta_h, theta_d, phi_d;
  };
  static HalfDiff half_diff(const Eigen::Vector3d& wi, const Eigen::Vector3d& wo);
  // The directions of half and difference angles (phi_h = 0).
  static std::pair<Eigen::Vector3d, Eigen::Vector3d> directions(const HalfDiff& a);
  // The node (i, j, k)'s angles.
  static HalfDiff node(int i, int j, int k);

  // BRDF per channel (1/sr) at half and difference angles: the nearest node, or trilinear
  // between the eight around; missing entries are left out of either (where the weight is all on
  // missing ones, the others' mean), and 0 where all eight are.
  enum class Lookup { nearest, trilinear };
  Rgb lookup(const HalfDiff& a, Lookup how) const;
  // The stored value (not scaled) of channel c at node (i, j, k).
  double stored(int c, int i, int j, int k) const { return values_[c * kEntries + index(i, j, k)]; }
  std::size_t missing() const;  // entries < 0, over the three channels

 private:
  MerlTable() = default;  // read() or tabulate() make one
  static std::size_t index(int i, int j, int k) { return (static_cast<std::size_t>(i) * kThetaD + j) * kPhiD + k; }
  std::vector<double> values_;  // 3 x kEntries, as stored
};

inline constexpr std::pair<MerlTable::Lookup, std::string_view> kMerlLookupNames[] = {
    {MerlTable::Lookup::nearest, "nearest"}, {MerlTable::Lookup::trilinear, "trilinear"}};
constexpr const auto& enum_names(MerlTable::Lookup) {
  return kMerlLookupNames;
}

// A MERL table as a BRDF (isotropic: the tangent does not matter).
class TabulatedBrdf final : public Brdf {
 public:
  TabulatedBrdf(std::shared_ptr<const MerlTable> table, MerlTable::Lookup lookup);
  Rgb value(const Eigen::Vector3d& wi, const Eigen::Vector3d& wo) const override;
  bool coloured() const override { return true; }

 private:
  std::shared_ptr<const MerlTable> table_;
  MerlTable::Lookup lookup_;
};

}  // namespace gonio::sim
