// The fit against known materials: samples drawn from per-texel Lafortune parameters (with
// noise) give the parameters back; degenerate data gives no NaN; the sample file keeps what
// was appended and drops a torn tail.

#include "gonio/fit/fit.h"

#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include <unistd.h>

#include <gtest/gtest.h>

#include "gonio/fit/sample_file.h"
#include "gonio/planner/brdf.h"

namespace gonio::fit {
namespace {

// A direction in the upper hemisphere within 75 degrees of the normal, from two uniforms.
void direction(double u, double v, float out[3]) {
  const double z = std::cos(75.0 * std::numbers::pi / 180) + u * (1 - std::cos(75.0 * std::numbers::pi / 180));
  const double r = std::sqrt(1 - z * z), phi = 2 * std::numbers::pi * v;
  out[0] = static_cast<float>(r * std::cos(phi));
  out[1] = static_cast<float>(r * std::sin(phi));
  out[2] = static_cast<float>(z);
}

struct Truth {
  std::vector<std::array<double, 3>> rho;  // per texel, per channel
  std::vector<Lobe> lobe;                  // per texel
  std::vector<Lobe> shared;                // lobes every texel has beside its own
};

// `per_texel` samples for each texel: random light, and a camera near the mirror direction
// one time in three (so the highlight is sampled, as a planned scan would), values with 1 %
// relative noise.
std::vector<Sample> draw(const Truth& truth, int per_texel, int channels, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  auto unit = [&] { return static_cast<double>(rng() >> 11) * 0x1.0p-53; };
  std::normal_distribution<double> noise(0.0, 0.01);
  std::vector<Sample> out;
  for (std::size_t i = 0; i < truth.rho.size(); ++i)
    for (int k = 0; k < per_texel; ++k) {
      Sample s;
      s.texel = static_cast<std::uint32_t>(i);
      direction(unit(), unit(), s.wi);
      if (k % 3 == 0) {
        // Near the mirror direction of wi.
        s.wo[0] = -s.wi[0] + static_cast<float>(0.08 * (unit() - 0.5));
        s.wo[1] = -s.wi[1] + static_cast<float>(0.08 * (unit() - 0.5));
        const double n2 = double(s.wo[0]) * s.wo[0] + double(s.wo[1]) * s.wo[1];
        if (n2 > 0.9) continue;
        s.wo[2] = static_cast<float>(std::sqrt(1 - n2));
      } else {
        direction(unit(), unit(), s.wo);
      }
      const double lobe = lafortune_lobe(truth.lobe[i], s.wi, s.wo) + lafortune_lobes(truth.shared, s.wi, s.wo);
      for (int c = 0; c < channels; ++c) s.value[c] = static_cast<float>((truth.rho[i][c] + lobe) * (1 + noise(rng)));
      s.weight = s.wi[2] * s.wo[2];
      out.push_back(s);
    }
  return out;
}

// Two materials side by side, different colours and lobes, each texel's diffuse a little its own.
Truth two_materials(std::size_t texels) {
  Truth t;
  for (std::size_t i = 0; i < texels; ++i) {
    const bool paint = i < texels / 2;
    const double shade = 1.0 + 0.1 * std::sin(0.37 * double(i));
    t.rho.push_back(paint ? std::array<double, 3>{0.30 * shade, 0.12 * shade, 0.08 * shade}
                          : std::array<double, 3>{0.20 * shade, 0.45 * shade, 0.25 * shade});
    t.lobe.push_back(paint ? Lobe{-1.0, 1.0, 60.0} : Lobe{-0.4, 0.4, 4.0});
  }
  return t;
}

// Mean relative error of the fitted BRDF against the truth over fresh directions.
double relative_brdf_error(const SvbrdfFit& fit, const Truth& truth, int channels) {
  const auto probe = draw(truth, 30, channels, 99);
  double err = 0, sum = 0;
  for (const Sample& s : probe) {
    const double want = lafortune_lobe(truth.lobe[s.texel], s.wi, s.wo) + lafortune_lobes(truth.shared, s.wi, s.wo);
    for (int c = 0; c < channels; ++c) {
      err += std::abs(fit.value(s.texel, c, s.wi, s.wo) - (truth.rho[s.texel][c] + want));
      sum += truth.rho[s.texel][c] + want;
    }
  }
  return err / sum;
}

TEST(Fit, RecoversTwoRgbMaterialsPerTexel) {
  const Truth truth = two_materials(200);
  const auto samples = draw(truth, 60, 3, 1);
  const SvbrdfFit fit = fit_svbrdf(samples, 200, 3, {});
  ASSERT_EQ(fit.fitted(), 200u);
  ASSERT_GE(fit.clusters.size(), 2u);
  double worst_rho = 0;
  for (std::size_t i = 0; i < 200; ++i)
    for (int c = 0; c < 3; ++c) worst_rho = std::max(worst_rho, std::abs(fit.rho(i, c) / truth.rho[i][c] - 1));
  EXPECT_LT(worst_rho, 0.02) << "rho_d within 2 % on every texel and channel";
  // Texels of one material share a cluster, and the two materials do not.
  EXPECT_NE(fit.cluster[0], fit.cluster[199]);
  int same_as_first = 0;
  for (std::size_t i = 0; i < 100; ++i) same_as_first += fit.cluster[i] == fit.cluster[0];
  EXPECT_GE(same_as_first, 95);
  // The lobes: the glossy one's exponent and the BRDF everywhere.
  const auto b = fit.beta(0);
  EXPECT_NEAR(b[3], 60.0, 6.0);
  EXPECT_NEAR(-b[1] / b[2], 1.0, 0.05);
  EXPECT_LT(relative_brdf_error(fit, truth, 3), 0.02);
  EXPECT_LT(fit.rms, 1.5);  // normalised residuals: about the 1 % noise over the 2 % sigma
}

TEST(Fit, WarmStartFromFewerSamplesReachesTheSameFit) {
  const Truth truth = two_materials(120);
  const auto samples = draw(truth, 60, 1, 2);
  const std::vector<Sample> first(samples.begin(), samples.begin() + static_cast<long>(samples.size() / 2));
  const SvbrdfFit cold = fit_svbrdf(samples, 120, 1, {});
  // The first half of the samples shows the first material alone: the second one's texels start
  // clusters of their own when they appear.
  const SvbrdfFit half = fit_svbrdf(first, 120, 1, {});
  ASSERT_EQ(half.fitted(), 60u);
  const SvbrdfFit warm = fit_svbrdf(samples, 120, 1, {}, &half);
  EXPECT_LT(relative_brdf_error(warm, truth, 1), 0.02);
  EXPECT_NEAR(relative_brdf_error(warm, truth, 1), relative_brdf_error(cold, truth, 1), 0.01);
  // Deterministic: the same samples, the same fit.
  const SvbrdfFit again = fit_svbrdf(samples, 120, 1, {});
  EXPECT_EQ(again.diffuse, cold.diffuse);
  EXPECT_EQ(again.scale, cold.scale);
}

TEST(Fit, TexelsThatNeverSawTheirHighlightTakeTheLobeOfTheirColour) {
  // One glossy material; half its texels, a little lighter (within the colour tolerance, so
  // k-means makes them a cluster of their own), were never seen near their highlight. Their
  // samples fit a lobe of 0 as well as any; the texels of like colour that were seen decide.
  Truth truth;
  for (std::size_t i = 0; i < 120; ++i) {
    truth.rho.push_back({i < 60 ? 0.30 : 0.32, 0, 0});
    truth.lobe.push_back({-1.0, 1.0, 60.0});
  }
  auto samples = draw(truth, 60, 1, 3);
  const auto unseen = [&](const Sample& s) {
    return s.texel >= 60 && lafortune_lobe(truth.lobe[s.texel], s.wi, s.wo) > 0.01 * truth.rho[s.texel][0];
  };
  const auto before = samples.size();
  std::erase_if(samples, unseen);
  ASSERT_GT(before - samples.size(), 600u);
  const SvbrdfFit fit = fit_svbrdf(samples, 120, 1, {});
  ASSERT_EQ(fit.fitted(), 120u);
  EXPECT_LT(relative_brdf_error(fit, truth, 1), 0.03) << "the probes look at every texel's highlight";
  for (std::size_t i = 60; i < 120; ++i) {
    const auto b = fit.beta(i);
    EXPECT_NEAR(std::pow(b[2], b[3]), 1.0, 0.1) << "texel " << i << ": its highlight's peak";
  }
}

// One material whose highlight the samples show a little wider or narrower region by region
// (exponents 57 to 63, as lookups err differently across a scan): the cost test alone splits it
// to fit each region's error; lobes closer than min_lobe_contrast stay one cluster.
TEST(Fit, LobesOfOneMaterialStayOneCluster) {
  Truth truth;
  for (std::size_t i = 0; i < 160; ++i) {
    truth.rho.push_back({0.25, 0, 0});
    truth.lobe.push_back({-1.0, 1.0, 57.0 + 2.0 * double(i / 40)});
  }
  const auto samples = draw(truth, 60, 1, 5);
  FitOptions cost_only;
  cost_only.min_lobe_contrast = 0.0;
  cost_only.min_brdf_contrast = 0.0;
  const SvbrdfFit split = fit_svbrdf(samples, 160, 1, cost_only);
  const SvbrdfFit one = fit_svbrdf(samples, 160, 1, {});
  std::printf("clusters: %zu by cost alone, %zu with the contrast; exponent %.2f\n", split.clusters.size(),
              one.clusters.size(), one.clusters.front().lobes.front().n);
  EXPECT_GE(split.clusters.size(), 2u);
  ASSERT_EQ(one.clusters.size(), 1u);
  EXPECT_EQ(one.clusters.front().lobes.size(), 1u);
  EXPECT_NEAR(one.clusters.front().lobes.front().n, 60.0, 1.5);
  EXPECT_LT(lobe_contrast(Lobe{-1.0, 1.0, 57.0}, Lobe{-1.0, 1.0, 63.0}), FitOptions{}.min_lobe_contrast);
  EXPECT_GT(lobe_contrast(Lobe{-1.0, 1.0, 60.0}, Lobe{-0.4, 0.4, 4.0}), 1.0);
  EXPECT_EQ(lobe_contrast(Lobe{-1.0, 1.0, 60.0}, Lobe{-1.0, 1.0, 60.0}), 0.0);
  // Symmetric, and finite where a lobe is 0 at some of the angles (c_z < 0: nothing at normal
  // incidence) or its value would under- or overflow a double.
  const Lobe grazing{-1.0, -0.5, 10.0}, other{-1.0, -0.5, 12.0}, huge{-2.0, 2.0, 500.0}, tiny{-0.1, 0.1, 500.0};
  EXPECT_EQ(lobe_contrast(grazing, other), lobe_contrast(other, grazing));
  EXPECT_NEAR(lobe_contrast(grazing, other), 2.0 * std::abs(std::log(0.75 + 0.25 * -0.5)),
              1e-9);                                                               // at 60 degrees only
  EXPECT_NEAR(lobe_contrast(huge, Lobe{-2.0, 2.0, 501.0}), std::log(2.0), 1e-9);   // values of 2^500 and 2^501
  EXPECT_NEAR(lobe_contrast(tiny, Lobe{-0.1, 0.1, 501.0}), std::log(10.0), 1e-9);  // of 10^-500 and 10^-501
}

// Four colours, each its own lobe, 50 texels each, and five texels of a colour between two of
// them (texels that straddle a border): the k-means starts one cluster per colour, the four
// materials apart, and the five join a neighbour rather than fit a lobe to themselves.
TEST(Fit, StartsOneClusterPerColourAndNoneForAFewStrayTexels) {
  const std::array<std::array<double, 3>, 4> colour{
      {{0.30, 0.12, 0.08}, {0.20, 0.45, 0.25}, {0.10, 0.15, 0.50}, {0.45, 0.45, 0.40}}};
  const std::array<Lobe, 4> lobe{Lobe{-1.0, 1.0, 60.0}, Lobe{-0.4, 0.4, 4.0}, Lobe{-0.8, 0.8, 20.0},
                                 Lobe{-0.6, 0.6, 8.0}};
  Truth truth;
  for (std::size_t i = 0; i < 205; ++i) {
    const std::size_t m = i / 50;
    const double shade = 1.0 + 0.05 * std::sin(0.37 * double(i));
    if (m < 4) {
      truth.rho.push_back({colour[m][0] * shade, colour[m][1] * shade, colour[m][2] * shade});
      truth.lobe.push_back(lobe[m]);
    } else {
      truth.rho.push_back({0.25, 0.285, 0.165});
      truth.lobe.push_back(lobe[0]);
    }
  }
  const auto samples = draw(truth, 40, 3, 5);
  const SvbrdfFit fit = fit_svbrdf(samples, 205, 3, {});
  ASSERT_EQ(fit.fitted(), 205u);
  EXPECT_EQ(fit.clusters.size(), 4u);
  for (std::size_t m = 0; m < 4; ++m) {
    int same = 0;
    for (std::size_t i = 50 * m; i < 50 * m + 50; ++i) same += fit.cluster[i] == fit.cluster[50 * m];
    EXPECT_EQ(same, 50) << "material " << m;
    for (std::size_t other = 0; other < m; ++other)
      EXPECT_NE(fit.cluster[50 * m], fit.cluster[50 * other]) << m << " and " << other;
  }
  EXPECT_LT(relative_brdf_error(fit, truth, 3), 0.02);
  EXPECT_EQ(fit.merges, 0);
  // Their colour is as near the first material's as the second's; their samples show the first's lobe.
  for (std::size_t i = 200; i < 205; ++i) EXPECT_EQ(fit.cluster[i], fit.cluster[0]) << "texel " << i;
  // Refitted warm, the five (a colour no cluster has) are too few to start one: the clusters
  // there take them.
  const SvbrdfFit again = fit_svbrdf(samples, 205, 3, {}, &fit);
  EXPECT_EQ(again.clusters.size(), 4u);
  EXPECT_EQ(again.merges, 0);
  for (std::size_t i = 200; i < 205; ++i) EXPECT_EQ(again.cluster[i], again.cluster[0]) << "texel " << i;
  // Counted as a group of their own, the five start a cluster; the lobe they would fit pays
  // nothing over the one they share, and the merge joins them to it.
  FitOptions any_size;
  any_size.min_cluster_texels = 1;
  const SvbrdfFit alone = fit_svbrdf(samples, 205, 3, any_size);
  EXPECT_EQ(alone.clusters.size(), 4u);
  EXPECT_EQ(alone.merges, 1);
  for (std::size_t i = 200; i < 205; ++i) EXPECT_EQ(alone.cluster[i], alone.cluster[0]) << "texel " << i;
  any_size.min_cluster_texels = 0;
  EXPECT_EQ(any_size.validate(), "min_cluster_texels must be at least 1");
  FitOptions few;  // fewer clusters allowed than the k-means would start: it starts fewer
  few.max_clusters = 3;
  EXPECT_EQ(few.validate(), "");
  EXPECT_EQ(fit_svbrdf(samples, 205, 3, few).clusters.size(), 3u);
}

// A weak, broad lobe (a tenth of the diffuse at its peak) on few texels: the cost test and the
// contrast alone split it by its samples' noise into lobes the samples cannot tell apart; the
// split's significance keeps it one.
TEST(Fit, AWeakLobeOnFewTexelsIsNotSplitByNoise) {
  Truth truth;
  for (std::size_t i = 0; i < 40; ++i) {
    truth.rho.push_back({0.55, 0, 0});
    truth.lobe.push_back({-0.25, 0.25, 2.0});
  }
  // Each guard alone keeps it one: the split's significance, and the whole BRDFs' contrast
  // (the lobe, 0.06 / sr at its peak on a diffuse of 0.55, is near the noise wherever it is).
  int split_without = 0, split_with = 0, split_brdf = 0, split_default = 0;
  for (std::uint64_t seed = 1; seed <= 8; ++seed) {
    const auto samples = draw(truth, 12, 1, seed);
    FitOptions without, significance, brdf;
    without.split_significance = 0.0;
    without.min_brdf_contrast = 0.0;
    significance.min_brdf_contrast = 0.0;
    brdf.split_significance = 0.0;
    split_without += fit_svbrdf(samples, 40, 1, without).clusters.size() > 1;
    split_with += fit_svbrdf(samples, 40, 1, significance).clusters.size() > 1;
    split_brdf += fit_svbrdf(samples, 40, 1, brdf).clusters.size() > 1;
    split_default += fit_svbrdf(samples, 40, 1, {}).clusters.size() > 1;
  }
  std::printf("split in %d of 8 draws without either guard, %d with the significance, %d with the BRDFs' contrast\n",
              split_without, split_with, split_brdf);
  EXPECT_GE(split_without, 1);
  EXPECT_EQ(split_with, 0);
  EXPECT_EQ(split_brdf, 0);
  EXPECT_EQ(split_default, 0);
  // The contrast itself: 1 % apart is one material, paint against clay is not.
  ClusterFit clay, near, paint;
  clay.diffuse = {0.55};
  clay.lobes = {{-0.25, 0.25, 2.0}};
  near = clay;
  near.diffuse = {0.555};
  paint.diffuse = {0.2};
  paint.lobes = {{-1.0, 1.0, 60.0}};
  EXPECT_NEAR(brdf_contrast(clay, near), std::log(0.555 / 0.55) + 0.0, 1e-3);
  EXPECT_GT(brdf_contrast(clay, paint), 0.5);
  EXPECT_DOUBLE_EQ(brdf_contrast(clay, paint), brdf_contrast(paint, clay));
}

// Forward scattering: c_xy beyond c_z, so that the peak at 60 degrees is three times the one at
// the normal. The pull towards a mirror lobe settles only what the samples leave open; these,
// up to 75 degrees, show the lobe as it is.
TEST(Fit, AnOffSpecularLobeIsFittedAsItsSamplesShowIt) {
  Truth truth;
  for (std::size_t i = 0; i < 100; ++i) {
    truth.rho.push_back({0.25, 0, 0});
    truth.lobe.push_back({-1.1, 1.0, 15.0});
  }
  const SvbrdfFit fit = fit_svbrdf(draw(truth, 40, 1, 7), 100, 1, {});
  ASSERT_EQ(fit.fitted(), 100u);
  const auto b = fit.beta(0);
  std::printf("c_xy / c_z %.4f, N %.2f\n", -b[1] / b[2], b[3]);
  EXPECT_NEAR(-b[1] / b[2], 1.1, 0.01);
  EXPECT_NEAR(b[3], 15.0, 1.5);
  EXPECT_LT(relative_brdf_error(fit, truth, 1), 0.02);
}

// Lobes that rise towards grazing (|c_xy| / c_z above 1, as measured materials' do), broad to
// sharp, each scaled so its mirror peak at 65 degrees is 3 / sr: the fit finds their shape, in
// one cluster, from the samples, not from a prior's.
struct OffMirror {
  double ratio, n;
};
class FitOffMirror : public ::testing::TestWithParam<OffMirror> {};

TEST_P(FitOffMirror, TheLobeComesOutAsTheSamplesShowIt) {
  const auto [ratio, n] = GetParam();
  const double s65 = std::pow(std::sin(65 * std::numbers::pi / 180), 2);
  const double cz = std::pow(3.0, 1.0 / n) / (ratio * s65 + 1 - s65);
  Truth truth;
  for (std::size_t i = 0; i < 100; ++i) {
    truth.rho.push_back({0.3, 0, 0});
    truth.lobe.push_back({-ratio * cz, cz, n});
  }
  const SvbrdfFit fit = fit_svbrdf(draw(truth, 60, 1, 11), 100, 1, {});
  ASSERT_EQ(fit.fitted(), 100u);
  const auto b = fit.beta(0);
  std::printf("truth |c_xy| / c_z %.2f, N %.0f: fitted %.4f, N %.2f, %zu clusters\n", ratio, n, -b[1] / b[2], b[3],
              fit.clusters.size());
  EXPECT_EQ(fit.clusters.size(), 1u);
  EXPECT_EQ(fit.clusters[0].lobes.size(), 1u) << "a lobe more than the truth has";
  EXPECT_FALSE(fit.clusters[0].lost);
  EXPECT_NEAR(-b[1] / b[2], ratio, 0.02 * ratio);
  EXPECT_NEAR(b[3], n, 0.1 * n);
  EXPECT_LT(relative_brdf_error(fit, truth, 1), 0.02);
}

INSTANTIATE_TEST_SUITE_P(Shapes, FitOffMirror,
                         ::testing::Values(OffMirror{1.2, 5}, OffMirror{1.2, 10}, OffMirror{1.2, 40},
                                           OffMirror{1.2, 80}, OffMirror{1.5, 5}, OffMirror{1.5, 10},
                                           OffMirror{1.5, 40}, OffMirror{1.5, 80}),
                         [](const auto& info) {
                           return "ratio" + std::to_string(static_cast<int>(info.param.ratio * 10)) + "_N" +
                                  std::to_string(static_cast<int>(info.param.n));
                         });

// A forward lobe and a broad retro-reflective one (a 40 % rise at back-scatter on the diffuse):
// one lobe cannot hold both, so the cluster takes a second, and the BRDF comes out as the truth
// is; a third is refused (the samples do not pay for it). With one lobe allowed the fit is
// several times as far off.
TEST(Fit, ASecondLobeIsTakenWhereTheSamplesPayForIt) {
  Truth truth;
  for (std::size_t i = 0; i < 100; ++i) {
    truth.rho.push_back({0.3, 0, 0});
    truth.lobe.push_back({-1.0, 1.0, 40.0});
  }
  truth.shared = {{0.5, 0.5, 3.0}};
  const auto samples = draw(truth, 60, 1, 17);
  const SvbrdfFit two = fit_svbrdf(samples, 100, 1, {});
  FitOptions one_lobe;
  one_lobe.max_lobes = 1;
  const SvbrdfFit one = fit_svbrdf(samples, 100, 1, one_lobe);
  const double e2 = relative_brdf_error(two, truth, 1), e1 = relative_brdf_error(one, truth, 1);
  std::printf("%zu clusters, lobes %s: BRDF error %.2f %%; one lobe: %zu clusters, %.2f %%\n", two.clusters.size(),
              describe(two.clusters.front().lobes).c_str(), 100 * e2, one.clusters.size(), 100 * e1);
  ASSERT_EQ(two.clusters.size(), 1u);
  ASSERT_EQ(two.clusters[0].lobes.size(), 2u);
  EXPECT_LT(e2, 0.01);
  EXPECT_GT(e1, 3 * e2);
  // The lobes as the truth has them, in either order.
  const auto& l = two.clusters[0].lobes;
  const Lobe& forward = l[0].c_xy < 0 ? l[0] : l[1];
  const Lobe& retro = l[0].c_xy < 0 ? l[1] : l[0];
  EXPECT_NEAR(forward.n, 40.0, 2.0);
  EXPECT_NEAR(retro.n, 3.0, 0.3);
  EXPECT_NEAR(retro.c_xy / retro.c_z, 1.0, 0.05);
  EXPECT_EQ(FitOptions{.max_lobes = 4}.validate(), "max_lobes must lie in [1, 3]");
}

// Texels seen once or twice, among texels seen often, of the same two materials: each takes the
// cluster its samples and colour fit best, and its diffuse colour from its own samples under that
// cluster's lobe; said apart from the texels fitted alone, in `how`. Off, they stay unfitted.
TEST(Fit, TexelsWithFewSamplesAreFittedThroughTheirCluster) {
  const Truth truth = two_materials(240);
  std::vector<Sample> samples = draw(truth, 40, 3, 3);
  // Texels 0-19 and 120-139 keep 1 or 2 of their samples, away from their highlight (where the
  // lobe is a tenth of the diffuse at most). On the highlight one sample cannot tell the diffuse
  // from the lobe's error: a 3 % error in paint's peak is a third of its blue diffuse.
  std::vector<int> kept(240, 0);
  std::erase_if(samples, [&](const Sample& s) {
    const bool sparse = s.texel < 20 || (s.texel >= 120 && s.texel < 140);
    if (!sparse) return false;
    if (lafortune_lobe(truth.lobe[s.texel], s.wi, s.wo) > 0.1 * truth.rho[s.texel][2]) return true;
    return ++kept[s.texel] > static_cast<int>(1 + s.texel % 2);
  });
  const SvbrdfFit fit = fit_svbrdf(samples, 240, 3, {});
  ASSERT_EQ(fit.clusters.size(), 2u);
  EXPECT_EQ(fit.fitted(), 240u);
  EXPECT_EQ(fit.fitted_alone(), 200u);
  double worst = 0;
  for (std::size_t i = 0; i < 240; ++i) {
    const bool sparse = i < 20 || (i >= 120 && i < 140);
    EXPECT_EQ(fit.how[i], sparse ? TexelFit::cluster : TexelFit::own) << i;
    if (!sparse) continue;
    EXPECT_EQ(fit.cluster[i], fit.cluster[i < 120 ? 60 : 180]) << "texel " << i << " in its material's cluster";
    EXPECT_EQ(fit.scale[i], 1.0f);
    for (int c = 0; c < 3; ++c) worst = std::max(worst, std::abs(fit.rho(i, c) / truth.rho[i][c] - 1));
  }
  std::printf("diffuse of texels seen once or twice: worst %.2f %% off\n", 100 * worst);
  EXPECT_LT(worst, 0.05);  // 1 % noise on one or two samples, and the lobe where they saw it

  FitOptions alone;
  alone.through_clusters = false;
  const SvbrdfFit without = fit_svbrdf(samples, 240, 3, alone);
  EXPECT_EQ(without.fitted(), 200u);
  EXPECT_EQ(without.how[0], TexelFit::none);
}

TEST(Fit, DegenerateDataGivesNoNaN) {
  // Every sample far from any highlight (base <= 0: the lobe and its derivatives vanish), one
  // texel with too few samples, one cluster of identical samples.
  std::vector<Sample> samples;
  for (int k = 0; k < 40; ++k) {
    Sample s;
    s.texel = k % 4 == 3 ? 2u : static_cast<std::uint32_t>(k % 2);
    s.wi[0] = 0.6f, s.wi[2] = 0.8f;
    s.wo[0] = 0.6f, s.wo[2] = 0.8f;  // the same side as wi: c_xy < 0 makes base small or negative
    s.value[0] = 0.25f;
    s.weight = 0.64f;
    samples.push_back(s);
  }
  samples.resize(samples.size() - 5);  // texel 2: ten minus a few
  FitOptions o;
  o.min_samples = 8;
  const SvbrdfFit fit = fit_svbrdf(samples, 4, 1, o);
  EXPECT_FALSE(fit.is_fitted(3));
  for (std::size_t i = 0; i < 4; ++i) {
    if (!fit.is_fitted(i)) continue;
    for (double v : fit.beta(i)) EXPECT_TRUE(std::isfinite(v)) << i;
    // Identical samples cannot tell diffuse from lobe; their sum is what they show.
    EXPECT_NEAR(fit.value(i, 0, samples[0].wi, samples[0].wo), 0.25, 1e-3);
  }
  const auto beta = fit.planner_beta(std::vector<double>(planner::kPaperBeta, planner::kPaperBeta + 4));
  EXPECT_EQ(beta[3 * 4 + 3], planner::kPaperBeta[3]);  // the unfitted texel keeps the fallback
  for (double v : beta) EXPECT_TRUE(std::isfinite(v));
  // Bad input is refused by name.
  samples[0].value[0] = std::nanf("");
  try {
    fit_svbrdf(samples, 4, 1, o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("not finite"), std::string::npos) << e.what();
  }
  EXPECT_THROW(fit_svbrdf(samples, 1, 1, o), std::invalid_argument);  // texel beyond the atlas
}

TEST(SampleFile, AppendsReadsAndDropsATornTail) {
  const auto dir = std::filesystem::temp_directory_path() / ("gonio-samples-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const auto file = dir / "samples.bin";
  const Truth truth = two_materials(10);
  const auto a = draw(truth, 5, 1, 3), b = draw(truth, 7, 1, 4);
  append_samples(file, 10, 1, 0, a);
  append_samples(file, 10, 1, 1, b);
  SampleSet set = read_samples(file);
  ASSERT_EQ(set.views, (std::vector<int>{0, 1}));
  EXPECT_EQ(set.of_view(1).size(), b.size());
  EXPECT_EQ(set.of_view(1)[3].value[0], b[3].value[0]);
  EXPECT_TRUE(set.note.empty());
  // A crash in the middle of the third record.
  append_samples(file, 10, 1, 2, a);
  std::filesystem::resize_file(file, std::filesystem::file_size(file) - 30);
  set = read_samples(file);
  EXPECT_EQ(set.views.size(), 2u);
  EXPECT_NE(set.note.find("view 2"), std::string::npos) << set.note;
  append_samples(file, 10, 1, 2, b);  // lands after view 1, the torn bytes cut away
  set = read_samples(file);
  ASSERT_EQ(set.views, (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(set.of_view(2).size(), b.size());
  // Another atlas, garbage, a sample beyond the atlas: refused naming the file.
  EXPECT_THROW(append_samples(file, 11, 1, 3, b), SampleFileError);
  std::ofstream(dir / "junk.bin") << "not samples at all, not even close";
  try {
    read_samples(dir / "junk.bin");
    FAIL();
  } catch (const SampleFileError& e) {
    EXPECT_NE(std::string(e.what()).find("junk.bin: is not a gonio sample file"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace gonio::fit
