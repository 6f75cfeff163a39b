// The simulator's ground truths that the fit does not assume: the general Lafortune form,
// microfacet GGX with Fresnel, MERL tables; read from configuration, rendered per pixel, seen
// per channel.
#include "gonio/sim/reflectance.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>

#include <gtest/gtest.h>
#include <unistd.h>

#include "../gl_support.h"
#include "../test_support.h"
#include "gonio/base/errors.h"
#include "gonio/motion/kinematics.h"
#include "gonio/sim/material_config.h"
#include "gonio/sim/merl.h"
#include "gonio/sim/scene.h"
#include "gonio/sim/sim_config.h"
#include "gonio/sim/virtual_camera.h"

namespace gonio::sim {
namespace {

namespace fs = std::filesystem;
constexpr double kPi = std::numbers::pi;
using test::Contains;

Eigen::Vector3d direction(double theta_deg, double phi_deg) {
  const double t = theta_deg * kPi / 180, p = phi_deg * kPi / 180;
  return {std::sin(t) * std::cos(p), std::sin(t) * std::sin(p), std::cos(t)};
}

TEST(Reflectance, TheGeneralLafortuneFormHoldsTheFitsModelAndMore) {
  const auto one = LafortuneBrdf::one_lobe(0.2, -1.1, 0.9, 12);
  const Eigen::Vector3d wi = direction(40, 0), wo = direction(35, 180);
  const double base = -1.1 * (wi.x() * wo.x() + wi.y() * wo.y()) + 0.9 * wi.z() * wo.z();
  EXPECT_NEAR(one->value(wi, wo)[1], 0.2 + std::pow(base, 12), 1e-12);
  EXPECT_FALSE(one->coloured());
  EXPECT_EQ(one->one_lobe(), (std::array<double, 4>{0.2, -1.1, 0.9, 12}));

  // Anisotropic (cx != cy): the plane of incidence turned by 90 degrees sees another lobe.
  const LafortuneBrdf aniso({0.1, 0.1, 0.1}, {{{-1.2, -1.2, -1.2}, {-0.8, -0.8, -0.8}, {0.9, 0.9, 0.9}, {20, 20, 20}}});
  EXPECT_FALSE(aniso.one_lobe().has_value());
  const double along = aniso.value(direction(50, 0), direction(50, 180))[0];
  const double across = aniso.value(direction(50, 90), direction(50, 270))[0];
  EXPECT_GT(along / across, 10.0) << along << " " << across;

  // Per channel, three lobes: each channel its own sum.
  const LafortuneBrdf three({0.3, 0.2, 0.1}, {{{-1, -1, -1}, {-1, -1, -1}, {1, 1, 1}, {5, 10, 20}},
                                              {{0, 0, 0}, {0, 0, 0}, {0.5, 0.4, 0.3}, {1, 1, 1}},
                                              {{-1.4, -1.4, -1.4}, {-1.4, -1.4, -1.4}, {1, 1, 1}, {60, 60, 60}}});
  EXPECT_TRUE(three.coloured());
  const Eigen::Vector3d i = direction(20, 0), o = direction(20, 180);
  for (int c = 0; c < 3; ++c) {
    const double n[] = {5, 10, 20}, cz[] = {0.5, 0.4, 0.3};
    const double mirror = i.z() * o.z() - (i.x() * o.x() + i.y() * o.y());
    const double want = std::array{0.3, 0.2, 0.1}[c] + std::pow(mirror, n[c]) + cz[c] * i.z() * o.z() +
                        std::pow(1.4 * -(i.x() * o.x() + i.y() * o.y()) + i.z() * o.z(), 60);
    EXPECT_NEAR(three.value(i, o)[c], want, 1e-12) << c;
  }
  EXPECT_EQ(three.value(direction(20, 0), direction(95, 0))[0], 0.0) << "below the surface";

  auto refusal = [](Rgb d, std::vector<LafortuneLobe> l) {
    return test::refusal_of<std::invalid_argument>([&] { LafortuneBrdf(d, std::move(l)); });
  };
  const LafortuneLobe ok{{-1, -1, -1}, {-1, -1, -1}, {1, 1, 1}, {10, 10, 10}};
  EXPECT_EQ(refusal({0.1, 0.1, 0.1}, {ok, ok, ok, ok}), "a Lafortune material has at most 3 lobes, not 4");
  EXPECT_EQ(refusal({0.1, 1.5, 0.1}, {ok}), "diffuse[1] 1.5 must lie in [0, 1]");
  LafortuneLobe bad = ok;
  bad.n[2] = 0;
  EXPECT_EQ(refusal({0.1, 0.1, 0.1}, {ok, bad}), "lobes[1].n[2] 0 must lie in (0, 10000]");
  bad = ok;
  bad.cz[0] = -0.5;
  EXPECT_TRUE(Contains(refusal({0.1, 0.1, 0.1}, {bad}), "lobes[0].cz[0] -0.5 must lie in [0, 1000]"));
}

TEST(Reflectance, FresnelMeetsItsLimits) {
  // Normal incidence: ((n - 1)^2 + k^2) / ((n + 1)^2 + k^2); grazing: 1.
  EXPECT_NEAR(fresnel(1.0, 1.5, 0.0), 0.04, 1e-12);
  EXPECT_NEAR(fresnel(1.0, 0.18, 3.4), (0.82 * 0.82 + 3.4 * 3.4) / (1.18 * 1.18 + 3.4 * 3.4), 1e-12);
  EXPECT_NEAR(fresnel(1e-9, 1.5, 0.0), 1.0, 1e-6);
  EXPECT_NEAR(fresnel(1e-9, 0.18, 3.4), 1.0, 1e-6);
  // A dielectric's reflectance rises monotonically towards grazing.
  double last = 0;
  for (double c = 1.0; c > 0.01; c -= 0.01) {
    EXPECT_GE(fresnel(c, 1.5, 0.0), last - 1e-12) << c;
    last = fresnel(c, 1.5, 0.0);
  }
}

// The directional albedo of f cos(theta_o) over the hemisphere, by the midpoint rule.
double albedo(const Brdf& f, const Eigen::Vector3d& wi, int c = 0) {
  const int T = 1500, P = 600;
  double sum = 0;
  for (int t = 0; t < T; ++t) {
    const double theta = (t + 0.5) * (kPi / 2) / T;
    for (int p = 0; p < P; ++p) {
      const double phi = (p + 0.5) * 2 * kPi / P;
      const Eigen::Vector3d wo(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta));
      sum += f.value(wi, wo)[c] * std::cos(theta) * std::sin(theta);
    }
  }
  return sum * (kPi / 2 / T) * (2 * kPi / P);
}

TEST(Reflectance, GgxIsReciprocalNormalisedAndAnisotropicWhereAsked) {
  Microfacet m;
  m.alpha_x = m.alpha_y = 0.3;
  m.conductor = true;
  m.eta = {1, 1, 1};
  m.k = {60, 60, 60};  // reflects nearly all: the lobe's own energy shows
  const MicrofacetBrdf mirror_like(m);
  // Lit from the normal, GGX's facets send 1 / (1 + alpha^2) of the light above the horizon
  // (P(tan^2 theta_h < 1)); masking takes a little more. Nothing is made.
  const double a = albedo(mirror_like, direction(0, 0));
  EXPECT_LT(a, 1.0 / 1.09);
  EXPECT_GT(a, 0.85);
  m.alpha_x = m.alpha_y = 0.1;
  const double sharp = albedo(MicrofacetBrdf(m), direction(0, 0));
  EXPECT_LT(sharp, 1.0 / 1.01);
  EXPECT_GT(sharp, 0.95);
  std::printf("directional albedo at normal incidence: %.4f (roughness 0.3), %.4f (0.1)\n", a, sharp);
  for (const auto& [i, o] : {std::pair{direction(30, 10), direction(60, 200)}, {direction(75, 0), direction(5, 90)}})
    EXPECT_NEAR(mirror_like.value(i, o)[0], mirror_like.value(o, i)[0], 1e-12 * mirror_like.value(i, o)[0]);

  // A Lambertian base alone reflects its albedo; Oren-Nayar at sigma 0 is Lambert.
  Microfacet matte;
  matte.alpha_x = matte.alpha_y = 0.2;
  matte.albedo = {0.6, 0.4, 0.2};
  const MicrofacetBrdf plastic(matte);
  EXPECT_TRUE(plastic.coloured());
  const Eigen::Vector3d i = direction(30, 0), o = direction(70, 90);  // far from the highlight
  const double spec = plastic.value(i, o)[2] - 0.2 / kPi;
  EXPECT_NEAR(plastic.value(i, o)[0] - spec, 0.6 / kPi, 1e-12);
  matte.base = Microfacet::Base::oren_nayar;
  EXPECT_NEAR(MicrofacetBrdf(matte).value(i, o)[0], plastic.value(i, o)[0], 1e-12);
  matte.sigma = 0.4;
  const double A = 1 - 0.5 * 0.16 / (0.16 + 0.33);
  const Eigen::Vector3d n = direction(0, 0);
  EXPECT_NEAR(MicrofacetBrdf(matte).value(n, n)[0] - (plastic.value(n, n)[0] - 0.6 / kPi), 0.6 / kPi * A, 1e-12);

  // Rougher across the tangent than along it: the highlight spreads across.
  Microfacet brushed;
  brushed.alpha_x = 0.05;
  brushed.alpha_y = 0.4;
  const MicrofacetBrdf b(brushed);
  const double along = b.value(direction(30, 0), direction(45, 180))[0];
  const double across = b.value(direction(30, 90), direction(45, 270))[0];
  EXPECT_GT(across / along, 5.0) << along << " " << across;

  auto refusal = [](Microfacet f) { return test::refusal_of<std::invalid_argument>([&] { MicrofacetBrdf{f}; }); };
  Microfacet f;
  f.alpha_x = 0;
  EXPECT_EQ(refusal(f), "roughness 0 must lie in [0.01, 1]");
  f = {};
  f.ior = 1.0;
  EXPECT_EQ(refusal(f), "ior 1 must lie in (1, 10]");
  f = {};
  f.conductor = true;
  f.eta = {0.2, -1, 0.2};
  f.k = {3, 3, 3};
  EXPECT_EQ(refusal(f), "eta[1] -1 must lie in [0.001, 100]");
}

// A MERL-format file written here from an analytic BRDF.
struct MerlFile {
  fs::path path = fs::temp_directory_path() / ("reflectance_test-" + std::to_string(::getpid()) + ".binary");
  ~MerlFile() { fs::remove(path); }
};

Microfacet ggx_plastic(double roughness) {
  Microfacet m;
  m.alpha_x = m.alpha_y = roughness;
  m.ior = 1.5;
  m.albedo = {0.3, 0.2, 0.1};
  return m;
}

TEST(Merl, AFileWrittenFromGgxReadsBackAtItsNodes) {
  const MicrofacetBrdf ggx(ggx_plastic(0.2));
  MerlFile f;
  MerlTable::tabulate(ggx).write(f.path);
  EXPECT_EQ(fs::file_size(f.path), 12 + 3 * 90 * 90 * 180 * 8u);
  const MerlTable t = MerlTable::read(f.path);
  const std::size_t below = t.missing();
  EXPECT_GT(below, 0u);
  EXPECT_EQ(below % 3, 0u);
  double worst = 0;
  for (int i = 0; i < 90; i += 3)
    for (int j = 0; j < 90; j += 3)
      for (int k = 0; k < 180; k += 7) {
        const MerlTable::HalfDiff a = MerlTable::node(i, j, k);
        const auto [wi, wo] = MerlTable::directions(a);
        const MerlTable::HalfDiff back = MerlTable::half_diff(wi, wo);
        ASSERT_NEAR(back.theta_h, a.theta_h, 1e-7);  // acos near 1: its precision is sqrt(eps)
        ASSERT_NEAR(back.theta_d, a.theta_d, 1e-7);
        if (j > 0) {
          ASSERT_NEAR(std::remainder(back.phi_d - a.phi_d, kPi), 0.0, 1e-9) << i << " " << j << " " << k;
        }
        if (wi.z() <= 0 || wo.z() <= 0) continue;  // missing: below the surface
        const Rgb want = ggx.value(wi, wo);
        for (auto how : {MerlTable::Lookup::nearest, MerlTable::Lookup::trilinear}) {
          const Rgb got = t.lookup(back, how);
          for (int c = 0; c < 3; ++c) {
            const double err = std::abs(got[c] - want[c]);
            worst = std::max(worst, err / std::max(want[c], 1e-9));
            ASSERT_LE(err, 1e-6 * std::max(want[c], 1e-3)) << i << " " << j << " " << k << " channel " << c;
          }
        }
      }
  std::printf("worst relative difference at the nodes: %.2e\n", worst);
}

TEST(Merl, MissingEntriesAreLeftOutAndBadFilesRefusedByName) {
  const MicrofacetBrdf ggx(ggx_plastic(0.3));
  MerlFile f;
  MerlTable::tabulate(ggx).write(f.path);
  // Mark node (10, 20, 30) missing in every channel, as MERL's measurements do.
  const std::size_t entry = (10 * 90 + 20) * 180 + 30;
  {
    std::fstream io(f.path, std::ios::in | std::ios::out | std::ios::binary);
    const double minus_one = -1.0;
    for (int c = 0; c < 3; ++c) {
      io.seekp(static_cast<std::streamoff>(12 + 8 * (c * MerlTable::kEntries + entry)));
      io.write(reinterpret_cast<const char*>(&minus_one), 8);
    }
  }
  const std::size_t below = MerlTable::tabulate(ggx).missing();
  const MerlTable t = MerlTable::read(f.path);
  EXPECT_EQ(t.missing(), below + 3);
  const MerlTable::HalfDiff at = MerlTable::node(10, 20, 30);
  const auto [wi, wo] = MerlTable::directions(at);
  const Rgb want = ggx.value(wi, wo);
  for (auto how : {MerlTable::Lookup::nearest, MerlTable::Lookup::trilinear}) {
    const Rgb got = t.lookup(at, how);
    // Exactly at a missing node the weight is all on it: the lookup takes the nodes beside it,
    // which this smooth BRDF keeps within a few per cent.
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], want[c], 0.05 * want[c]) << c;
  }
  MerlTable::HalfDiff near = at;
  near.phi_d += 0.3 * kPi / 180;  // 0.3 of a phi_d step towards the next node
  const Rgb got = t.lookup(near, MerlTable::Lookup::trilinear);
  const Rgb next = ggx.value(MerlTable::directions(MerlTable::node(10, 20, 31)).first,
                             MerlTable::directions(MerlTable::node(10, 20, 31)).second);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], next[c], 0.02 * next[c] + 0.05 * std::abs(next[c] - want[c]));

  auto refusal = [](const fs::path& p) { return test::refusal_of<std::runtime_error>([&] { MerlTable::read(p); }); };
  // A NaN entry.
  {
    std::fstream io(f.path, std::ios::in | std::ios::out | std::ios::binary);
    const double nan = std::nan("");
    io.seekp(static_cast<std::streamoff>(12 + 8 * (MerlTable::kEntries + 1234)));
    io.write(reinterpret_cast<const char*>(&nan), 8);
  }
  EXPECT_EQ(refusal(f.path), "MERL file '" + f.path.string() + "' holds NaN at green entry 1234");
  // The wrong size.
  fs::resize_file(f.path, 1000);
  EXPECT_EQ(refusal(f.path),
            "MERL file '" + f.path.string() +
                "' holds 1000 bytes, not the 34992012 of 90 x 90 x 180 x 3 doubles and their dimensions");
  // Other dimensions.
  {
    std::ofstream o(f.path, std::ios::binary);
    const std::int32_t dims[3] = {90, 90, 360};
    o.write(reinterpret_cast<const char*>(dims), sizeof dims);
  }
  EXPECT_EQ(refusal(f.path),
            "MERL file '" + f.path.string() + "' has dimensions 90 x 90 x 360, not MERL's 90 x 90 x 180");
  EXPECT_TRUE(Contains(refusal("/no/such.binary"), "cannot read the MERL file '/no/such.binary'"));
}

// MERL's index mapping, against its reference reader: theta_h = pi/8 is row 45 (90 sqrt(1/4)),
// theta_d = pi/4 row 45, and phi_d = -pi/4 folds by reciprocity to 3 pi/4, column 135. A file
// whose every entry is its own index says where a lookup reads.
TEST(Merl, ReadsTheEntryMerlsOwnIndexingNames) {
  MerlFile f;
  {
    std::ofstream o(f.path, std::ios::binary);
    const std::int32_t dims[3] = {90, 90, 180};
    o.write(reinterpret_cast<const char*>(dims), sizeof dims);
    for (int c = 0; c < 3; ++c)
      for (std::size_t e = 0; e < MerlTable::kEntries; ++e) {
        const double v = static_cast<double>(e);
        o.write(reinterpret_cast<const char*>(&v), 8);
      }
  }
  const MerlTable t = MerlTable::read(f.path);
  auto entry = [&](double theta_h, double theta_d, double phi_d) {
    return t.lookup({theta_h, theta_d, phi_d}, MerlTable::Lookup::nearest)[1] / MerlTable::kScale[1];
  };
  EXPECT_NEAR(entry(kPi / 8, kPi / 4, -kPi / 4), (45.0 * 90 + 45) * 180 + 135, 1e-6);
  EXPECT_NEAR(entry(0, 0, 0), 0, 1e-9);
  EXPECT_NEAR(entry(kPi / 2 * (10.0 / 90) * (10.0 / 90), kPi / 2 * 30.0 / 90, kPi * 100.0 / 180),
              (10.0 * 90 + 30) * 180 + 100, 1e-6);
  EXPECT_NEAR(t.stored(2, 1, 2, 3), (1.0 * 90 + 2) * 180 + 3, 0.0);
}

std::string refusal(const std::string& material, const std::string& file = "s.toml") {
  return test::refusal_of<base::ConfigError>(
      [&] { SimConfig::parse("[sim.scene]\nmaterial = " + material + "\n", file); });
}

TEST(MaterialConfig, EveryFormReadsAndEveryMistakeIsNamed) {
  const SimConfig lafortune = SimConfig::parse(
      "[sim.scene]\nmaterial = { diffuse = [0.1, 0.2, 0.3], lobes = [{ cx = -1.2, cy = -1.0, cz = 0.9, n = [8, 9, 10] "
      "}] }\n",
      "s.toml");
  const Brdf& l = lafortune.scene.material->at(Eigen::Vector3d::UnitZ());
  EXPECT_TRUE(l.coloured());
  EXPECT_EQ(lafortune.scene.material->description(), "lafortune");
  const Eigen::Vector3d wi = direction(30, 0), wo = direction(30, 180);
  EXPECT_NEAR(l.value(wi, wo)[2], 0.3 + std::pow(1.2 * 0.25 + 0.9 * 0.75, 10), 1e-9);

  const SimConfig ggx = SimConfig::parse(
      "[sim.scene]\nmaterial = { model = \"ggx\", roughness = [0.1, 0.2], eta = [0.2, 0.9, 1.1], k = [3.9, 2.4, 2.2] "
      "}\n",
      "s.toml");
  const auto* m = dynamic_cast<const MicrofacetBrdf*>(&ggx.scene.material->at(Eigen::Vector3d::UnitZ()));
  ASSERT_NE(m, nullptr);
  EXPECT_TRUE(m->parameters().conductor);
  EXPECT_EQ(m->parameters().alpha_y, 0.2);
  EXPECT_EQ(m->parameters().k[0], 3.9);

  const SimConfig mixed = SimConfig::parse(
      "[sim.scene]\nmaterial = { model = \"mixed\", above = { model = \"ggx\", roughness = 0.3, albedo = 0.5 }, below "
      "= "
      "\"clay\" }\n",
      "s.toml");
  EXPECT_NE(dynamic_cast<const MicrofacetBrdf*>(&mixed.scene.material->at(Eigen::Vector3d::UnitZ())), nullptr);
  EXPECT_EQ(mixed.scene.material->at(-Eigen::Vector3d::UnitZ()).one_lobe()->at(0), 0.55);
  const SimConfig patches = SimConfig::parse(
      "[sim.scene]\nmaterial = { model = \"patches\", materials = [\"clay\", [0.1, -1.3, 1.0, 40]] }\n", "s.toml");
  int seen[2] = {0, 0};
  for (int k = 0; k < 200; ++k) {
    const auto b = patches.scene.material->at(direction(k * 0.9, k * 7.3)).one_lobe();
    ++seen[(*b)[0] == 0.55 ? 0 : 1];
  }
  EXPECT_GT(seen[0], 0);
  EXPECT_GT(seen[1], 0);

  EXPECT_EQ(refusal("{ model = \"ggx\" }"), "s.toml:2: sim.scene.material.roughness: missing");
  EXPECT_EQ(refusal("{ model = \"ggx\", roughness = 2 }"),
            "s.toml:2: sim.scene.material: roughness 2 must lie in [0.01, 1]");
  EXPECT_EQ(refusal("{ model = \"ggx\", roughness = 0.1, ior = 1.5, eta = 1, k = 2 }"),
            "s.toml:2: sim.scene.material.ior: is a dielectric's; a conductor (eta, k) has none");
  EXPECT_EQ(refusal("{ model = \"ggx\", roughness = 0.1, sigma_deg = 10 }"),
            "s.toml:2: sim.scene.material.sigma_deg: is Oren-Nayar's: it needs base = \"oren-nayar\"");
  EXPECT_EQ(refusal("{ model = \"ggx\", roughness = 0.1, shine = 1 }"),
            "s.toml:2: sim.scene.material.shine: unknown key");
  EXPECT_EQ(refusal("{ model = \"velvet\" }"),
            "s.toml:2: sim.scene.material.model: must be lafortune, ggx, merl, mixed or patches, not 'velvet'");
  EXPECT_EQ(refusal("{ lobes = [{ cx = -1, cz = 1, n = 10 }] }"), "s.toml:2: sim.scene.material.lobes[0].cy: missing");
  EXPECT_EQ(refusal("{ lobes = [{ cx = -1, cy = -1, cz = [1, 2], n = 10 }] }"),
            "s.toml:2: sim.scene.material.lobes[0].cz: takes one number or three (red, green, blue)");
  EXPECT_EQ(refusal("{ diffuse = 0.1, lobes = [{ cx = -1, cy = -1, cz = -1, n = 10 }] }"),
            "s.toml:2: sim.scene.material: lobes[0].cz[0] -1 must lie in [0, 1000] (a lobe is not negative towards the "
            "normal)");
  EXPECT_EQ(refusal("{ model = \"mixed\", above = \"clay\" }"), "s.toml:2: sim.scene.material.below: missing");
  EXPECT_EQ(refusal("{ model = \"mixed\", above = \"clay\", below = \"mixed\" }"),
            "s.toml:2: sim.scene.material.below: 'mixed' is not clay, paint, metal, mixed, patches, [rho_d, c_xy, c_z, "
            "N] or a material table");
  EXPECT_TRUE(Contains(refusal("{ model = \"merl\", file = \"gone.binary\" }", "/etc/rig.toml"),
                       "/etc/rig.toml:2: sim.scene.material.file: cannot read the MERL file '/etc/gone.binary'"));
  EXPECT_EQ(refusal("7"),
            "s.toml:2: sim.scene.material: must be clay, paint, metal, mixed, patches, [rho_d, c_xy, "
            "c_z, N] or a material table");
}

TEST(MaterialConfig, ACommandLineNamesNumbersOrAFile) {
  EXPECT_EQ(material_from_spec("paint")->description(), "paint");
  EXPECT_EQ(material_from_spec("0.3,-1.17,1,9")->at(Eigen::Vector3d::UnitX()).one_lobe(),
            (std::array<double, 4>{0.3, -1.17, 1, 9}));
  auto refusal = [](const std::string& spec) {
    return test::refusal_of<base::ConfigError>([&] { material_from_spec(spec); });
  };
  EXPECT_EQ(refusal("0.3,x,1,9"), "material '0.3,x,1,9': 'x' is not a number");
  EXPECT_EQ(refusal("0.3,-1,1"), "material '0.3,-1,1': a material takes rho_d, c_xy, c_z, N");
  EXPECT_EQ(refusal("velvet"),
            "the command line: material: 'velvet' is not clay, paint, metal, mixed, patches, "
            "[rho_d, c_xy, c_z, N] or a material table");
  const fs::path file = fs::temp_directory_path() / ("material-" + std::to_string(::getpid()) + ".toml");
  std::ofstream(file) << "model = \"ggx\"\nroughness = 0.25\nior = 1.4\n";
  EXPECT_NE(dynamic_cast<const MicrofacetBrdf*>(&material_from_spec(file.string())->at(Eigen::Vector3d::UnitZ())),
            nullptr);
  std::ofstream(file) << "model = \"ggx\"\nroughness = 0.25\nior = 0.5\n";
  EXPECT_TRUE(Contains(refusal(file.string()), ": material: ior 0.5 must lie in (1, 10]")) << refusal(file.string());
  EXPECT_EQ(refusal(file.string()).rfind(file.string(), 0), 0u) << "names the file first";
  fs::remove(file);
}

using gonio::test::have_gl;

SimConfig scene_config(std::shared_ptr<const SceneMaterial> material) {
  SimConfig s;
  s.camera_fov = 20 * kPi / 180;
  s.lamp_intensity = 5;
  s.scene.mesh = "sphere";
  s.scene.radius = 0.12;
  s.scene.material = std::move(material);
  return s;
}

const std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> kPoses = {
    {{0.6, 0.0, 0.0}, {0.0, 0.4596, 0.4596}},
    {{0.0, -0.6, 0.0}, {0.3, -0.5, 0.3}},
    {{0.3, -0.4, 0.3}, {-0.4, -0.3, 0.35}},
    {{0.42, 0.0, 0.42}, {0.42, 0.0, 0.42}}};  // the light beside the camera: the highlight's peak

// A MERL file written from GGX renders as that GGX, pixel by pixel, channel by channel.
TEST(SceneTruth, AMerlFileRendersAsTheGgxItWasWrittenFrom) {
  if (!have_gl()) GTEST_SKIP() << "no GL context";
  const auto ggx = std::make_shared<const MicrofacetBrdf>(ggx_plastic(0.2));
  MerlFile f;
  MerlTable::tabulate(*ggx).write(f.path);
  const auto merl = std::make_shared<const TabulatedBrdf>(std::make_shared<const MerlTable>(MerlTable::read(f.path)),
                                                          MerlTable::Lookup::trilinear);
  Scene analytic(scene_config(std::make_shared<const SceneMaterial>(SceneMaterial::uniform(ggx, "ggx"))));
  Scene tabulated(scene_config(std::make_shared<const SceneMaterial>(SceneMaterial::uniform(merl, "merl"))));
  ASSERT_EQ(analytic.channels(), 3);
  ASSERT_EQ(tabulated.channels(), 3);
  std::vector<double> rel;
  for (const auto& [camera, light] : kPoses) {
    drivers::RigPose pose;
    pose.camera_in_object = camera;
    pose.light_in_object = light;
    const auto a = analytic.radiance(pose, 1.0, 320, 240), t = tabulated.radiance(pose, 1.0, 320, 240);
    ASSERT_EQ(a.size(), 3u * 320 * 240);
    for (std::size_t k = 0; k < a.size(); ++k)
      if (a[k] > 0) rel.push_back(std::abs(t[k] / a[k] - 1));
  }
  std::sort(rel.begin(), rel.end());
  const double median = rel[rel.size() / 2], p99 = rel[rel.size() * 99 / 100], worst = rel.back();
  const auto off = static_cast<std::size_t>(rel.end() - std::upper_bound(rel.begin(), rel.end(), 0.01));
  std::printf(
      "MERL from GGX 0.2: %zu lit values, relative difference median %.2e, 99th pct %.2e, worst %.2e; %zu "
      "beyond 1 %%\n",
      rel.size(), median, p99, worst, off);
  EXPECT_GT(rel.size(), 30000u);
  EXPECT_LT(p99, 0.01);
  EXPECT_LT(median, 0.002);
  EXPECT_LT(off, rel.size() / 500);
}

// A coloured truth reaches a colour camera per channel; a grey camera sees the channels' mean.
TEST(SceneTruth, AColouredMaterialIsPhotographedPerChannel) {
  if (!have_gl()) GTEST_SKIP() << "no GL context";
  const auto lambert = std::make_shared<const LafortuneBrdf>(Rgb{0.30, 0.15, 0.05}, std::vector<LafortuneLobe>{});
  Scene scene(scene_config(std::make_shared<const SceneMaterial>(SceneMaterial::uniform(lambert, "lambert"))));
  ASSERT_EQ(scene.channels(), 3);
  drivers::RigPose pose;
  pose.camera_in_object = kPoses[0].first;
  pose.light_in_object = kPoses[0].second;
  const std::vector<float> L = scene.radiance(pose, 1.0, 64, 48);
  std::size_t lit = 0;
  for (std::size_t p = 0; p < L.size() / 3; ++p) {
    if (L[3 * p] <= 0) continue;
    ++lit;
    EXPECT_NEAR(L[3 * p + 1] / L[3 * p], 0.5, 1e-5);
    EXPECT_NEAR(L[3 * p + 2] / L[3 * p], 1.0 / 6, 1e-5);
  }
  EXPECT_GT(lit, 300u);

  SensorModel model;
  model.width = 64;
  model.height = 48;
  model.read_noise = 0;
  model.dark_current = 0;
  model.electrons_per_radiance_second = 1e9;  // shot noise far below the colours' differences
  model.full_well = 1e7;
  model.bits = 16;
  VirtualCamera camera(model, [&](int, int) { return L; });
  camera.set_exposure(1e-3);
  camera.set_format(drivers::PixelFormat::rgb16);
  const drivers::Frame rgb = camera.capture(1.0);
  camera.set_format(drivers::PixelFormat::mono16);
  const drivers::Frame grey = camera.capture(1.0);
  for (std::size_t p = 0; p < L.size() / 3; ++p) {
    if (L[3 * p] <= 0.05 * *std::max_element(L.begin(), L.end())) continue;
    for (int c = 0; c < 3; ++c)
      EXPECT_NEAR(rgb.pixels[3 * p + c], camera.expected_counts(L[3 * p + c], c), 0.01 * rgb.pixels[3 * p + c] + 2)
          << p << " " << c;
    EXPECT_NEAR(grey.pixels[p], camera.expected_counts((L[3 * p] + L[3 * p + 1] + L[3 * p + 2]) / 3),
                0.01 * grey.pixels[p] + 2);
  }
}

// A border between two materials is as sharp as the camera resolves: each pixel is one material
// or the other, never a blend (the truth is evaluated at the pixel's own surface point).
TEST(SceneTruth, ABorderIsSharpAtTheCamerasResolution) {
  if (!have_gl()) GTEST_SKIP() << "no GL context";
  const auto dark = LafortuneBrdf::one_lobe(0.1, 0, 0, 1), light = LafortuneBrdf::one_lobe(0.5, 0, 0, 1);
  Scene scene(scene_config(std::make_shared<const SceneMaterial>(SceneMaterial::mixed(light, dark, "halves"))));
  drivers::RigPose pose;
  pose.camera_in_object = {0.6, 0.0, 0.0};  // the equator across the middle of the image
  pose.light_in_object = {0.6, 0.05, 0.05};
  Scene all_light(scene_config(std::make_shared<const SceneMaterial>(SceneMaterial::uniform(light, "light"))));
  const auto m = scene.radiance(pose, 1.0, 400, 300), l = all_light.radiance(pose, 1.0, 400, 300);
  std::size_t dark_px = 0, light_px = 0, blend = 0;
  for (std::size_t k = 0; k < m.size(); ++k) {
    if (l[k] <= 0) continue;
    const double r = m[k] / l[k];
    if (std::abs(r - 1) < 1e-5)
      ++light_px;
    else if (std::abs(r - 0.2) < 1e-5)
      ++dark_px;
    else
      ++blend;
  }
  EXPECT_GT(dark_px, 5000u);
  EXPECT_GT(light_px, 5000u);
  EXPECT_EQ(blend, 0u);
}

}  // namespace
}  // namespace gonio::sim
