#pragma once
// The spatially varying BRDF fitted to a scan's samples, in the manner of Lensch et al. (ACM ToG
// 2003, "Image-based reconstruction of spatial appearance and geometric detail"): texels are
// clustered by diffuse colour (k-means), each cluster gets a Lafortune lobe by non-linear least
// squares (Ceres), and up to max_lobes where each added lobe pays as a split must; the cluster
// that fits worst is split along its parameter covariance while a split pays; a cluster goes
// into another whose lobes fit it as well; texels go to the cluster that fits them best; finally
// each texel keeps its own diffuse colour and a non-negative weight of its cluster's lobes:
//   f_i,c(wi, wo) = rho_i,c + t_i sum_j max(0, c_xy,j (wi.x wo.x + wi.y wo.y) + c_z,j wi.z wo.z)^N_j.
// RGB: a diffuse value per channel, the lobes shared.

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "gonio/fit/resample.h"

namespace gonio::fit {

struct FitOptions {
  int max_clusters = 6;
  // A cluster starts with one lobe and gains another (up to this many) where the samples pay for
  // it by the tests a split passes: its cost lower by split_gain, the new lobe unlike the others
  // (min_lobe_contrast) and apart from each by split_significance standard deviations.
  int max_lobes = 3;
  // The k-means on diffuse colour starts this many clusters at most (and no more than
  // max_clusters); centres of like colour (colour_tolerance) are one.
  int initial_clusters = 6;
  // A cluster's lobe is fitted to this many texels at least: a smaller colour group joins the
  // nearest, and a split leaving fewer on one side is refused.
  int min_cluster_texels = 10;
  int rounds = 2;       // reassignments after the splits
  int min_samples = 3;  // a texel with fewer is not fitted alone (it has 1 + channels unknowns)
  // A texel with fewer samples (one at least) is fitted through its cluster: its diffuse colour
  // from its own samples under the lobe of the cluster that fits them best, its weight 1 (one
  // sample leaves one unknown per channel).
  bool through_clusters = true;
  int max_cluster_samples = 20000;  // a cluster's lobe is fitted to at most this many
  // A sample's standard deviation: relative_noise * value + absolute_noise (1/sr).
  double relative_noise = 0.02, absolute_noise = 1e-3;
  double split_gain = 0.05;  // a split stays when it lowers its cluster's cost by this share (a merge: raises by less)
  // Lobes closer than this are one material (lobe_contrast): a split into two such is refused,
  // whatever their colours, and two such clusters of like colour merge. The split's cost test alone keeps splits that
  // fit the lookups' systematic errors, region by region, once samples are many.
  double min_lobe_contrast = 0.15;
  // Clusters of alike colour whose whole BRDFs (diffuse and lobe, brdf_contrast) differ by less
  // than this are one material too, whatever their lobes: a weak lobe on a bright diffuse is
  // fitted to many shapes that the samples cannot tell apart.
  double min_brdf_contrast = 0.03;
  // A split's two lobes must differ by this many standard deviations of their estimates
  // (Mahalanobis, ceres::Covariance; 0: not asked): a weak lobe on few texels is not split by
  // noise.
  double split_significance = 3.0;
  double max_exponent = 500;
  double huber = 3.0;  // residuals beyond this many sigma count linearly (outliers)
  // A texel's lobe weight t is drawn towards its cluster's (1) as strongly as this many of its
  // own samples: a texel never seen near its highlight keeps the cluster's lobe instead of an
  // unconstrained one.
  double lobe_prior = 1.0;
  // A cluster's lobe is drawn towards a mirror lobe, its peak at grazing angles as high as the one
  // at the normal ((|c_xy| / c_z)^N), as strongly as this many samples within e^±0.3 of that shape
  // and by a logarithm of the distance beyond (Cauchy's loss): where no view measured grazing
  // angles, the lobe stays as high there as where views did; where the samples show it rising
  // towards grazing, it rises.
  double mirror_prior = 1.0;
  // Texels go to the cluster that fits them best, counting the distance of their diffuse colour
  // from the cluster's in units of colour_tolerance (relative), weighted as colour_prior samples.
  double colour_prior = 1.0, colour_tolerance = 0.1;
  std::uint64_t seed = 1;
  std::string validate() const;
};

struct Lobe {
  double c_xy = -0.8, c_z = 0.8, n = 10.0;
};

struct ClusterFit {
  std::vector<double> diffuse;                     // the cluster's, per channel
  std::vector<Lobe> lobes = std::vector<Lobe>(1);  // one at least; the first is the one it started with
  std::size_t texels = 0;
  double cost = 0.0;  // of its texels, each with its own diffuse and weight
  Lobe start;         // the shape its first lobe's last cold fit began from
  // The samples hold a highlight the lobe does not show (N at a bound, or the lobe below half
  // the excess at most bright samples): a failed fit, not a material.
  bool lost = false;
};

// How a texel was fitted.
enum class TexelFit : std::uint8_t {
  none,     // not at all: no samples (or through_clusters off and too few)
  cluster,  // through its cluster: fewer than min_samples
  own,      // on its own: its diffuse colour and lobe weight from min_samples or more
};

struct SvbrdfFit {
  int channels = 1;
  std::vector<ClusterFit> clusters;
  std::vector<int> cluster;    // per texel; -1: not fitted
  std::vector<TexelFit> how;   // per texel
  std::vector<float> diffuse;  // per texel x channels
  std::vector<float> scale;    // per texel, its cluster lobe's weight t >= 0
  std::vector<int> samples;    // per texel
  double rms = 0.0;            // of the normalised residuals (model - value) / sigma
  int splits = 0;
  int merges = 0;   // clusters merged into one whose lobe fits them as well
  int dropped = 0;  // clusters whose lobe lost the samples' highlight, their texels given to the others

  std::size_t texels() const { return cluster.size(); }
  // Texels with parameters, on their own or through their cluster.
  std::size_t fitted() const;
  std::size_t fitted_alone() const;
  bool is_fitted(std::size_t texel) const { return cluster[texel] >= 0; }
  bool fitted_alone(std::size_t texel) const { return how[texel] == TexelFit::own; }
  // One-lobe Lafortune parameters of a fitted texel's lobe j (rho_d the channels' mean for the
  // first lobe, 0 for the others, so the lobes' values add up to the texel's BRDF; the weight
  // folded into the lobe: c t^(1/N)); a lobe the cluster lacks is 0. The planner plans on the
  // first lobe's.
  std::array<double, 4> beta(std::size_t texel, std::size_t lobe = 0) const;
  // The most lobes any cluster has.
  std::size_t max_lobes() const;
  // A fitted texel's BRDF in channel c.
  double value(std::size_t texel, int c, const float wi[3], const float wo[3]) const;
  // The diffuse colour of a fitted texel's channel c.
  double rho(std::size_t texel, int c) const { return diffuse[texel * channels + c]; }
  // Per texel beta for the planner (texels x 4, row-major): fitted texels their own, the rest
  // `fallback`.
  std::vector<double> planner_beta(std::span<const double> fallback) const;
};

// samples index texels [0, texels). warm: a fit of fewer samples of the same atlas to start from
// (its clusters), as after each view. Throws std::invalid_argument for bad options or samples.
SvbrdfFit fit_svbrdf(std::span<const Sample> samples, std::size_t texels, int channels, const FitOptions& options,
                     const SvbrdfFit* warm = nullptr);

// Lafortune value with the guard the fit uses: 0 where the lobe's base is <= 0.
double lafortune_lobe(const Lobe& lobe, const float wi[3], const float wo[3]);
// The sum of lobes.
double lafortune_lobes(std::span<const Lobe> lobes, const float wi[3], const float wo[3]);
// "(c_xy, c_z, N) + ...", for logs and the CLI.
std::string describe(std::span<const Lobe> lobes);

// How far apart two lobes look: the largest |ln| ratio of their values in the mirror direction at
// incidence 0, 30 and 60 degrees, and of their exponents (a width); infinite where one lobe is 0
// and the other not.
double lobe_contrast(const Lobe& a, const Lobe& b);
// Of two clusters' lobes, pair by pair in order (a split's halves start from their parent's);
// infinite where their counts differ.
double lobe_contrast(std::span<const Lobe> a, std::span<const Lobe> b);

// How far apart two clusters' BRDFs (diffuse and lobe) look: the largest |ln| ratio over the
// channels, in the mirror direction from the normal to 75 degrees, back-scatter at 30 and 60
// degrees and across the plane of incidence at 45; infinite where one is 0 and the other not.
double brdf_contrast(const ClusterFit& a, const ClusterFit& b);

}  // namespace gonio::fit
