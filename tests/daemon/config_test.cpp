// The daemon's and the scans' configuration files: the bundled ones load, bad ones are refused
// naming the file, the line and the key.

#include <gtest/gtest.h>

#include <numbers>

#include "../test_support.h"
#include "gonio/daemon/daemon_config.h"
#include "gonio/daemon/scan_spec.h"
#include "gonio/device/rig_config.h"
#include "gonio/fit/radiometry.h"
#include "gonio/rig/placement_calibration.h"

namespace gonio::daemon {
namespace {

using gonio::test::Contains;
constexpr double kDeg = std::numbers::pi / 180.0;

std::string refusal(const std::string& text) {
  try {
    ScanSpec::parse(text, "s.toml");
  } catch (const base::ConfigError& e) {
    return e.what();
  }
  return "accepted";
}

TEST(ScanSpec, TheBundledScanLoadsWithItsDocumentedDefaults) {
  const ScanSpec s = ScanSpec::load(std::string(GONIO_SOURCE_DIR) + "/config/scan.toml");
  EXPECT_EQ(s.object.mesh, "torus");
  EXPECT_NEAR(s.object.radius, 0.1, 1e-12);
  EXPECT_EQ(s.budget.views, 12);
  EXPECT_EQ(s.planner.views, 12);
  EXPECT_EQ(s.planner.strategy, planner::Strategy::planner);
  EXPECT_EQ(s.planner.atlas, 128);
  EXPECT_NEAR(s.planner.min_separation, 5 * kDeg, 1e-12);
  EXPECT_EQ(s.capture.frames, 5);
  EXPECT_FALSE(s.budget.p90_log10_u.has_value());
  // Every key it documents is the default, except those marked as examples.
  const ScanSpec d = ScanSpec::parse("[object]\nmesh = \"torus\"\n", "d.toml");
  EXPECT_EQ(d.planner.beta, s.planner.beta);
  EXPECT_EQ(d.planner.refine_evaluations, s.planner.refine_evaluations);
  EXPECT_FALSE(d.planner.motion_cost);
  EXPECT_EQ(d.planner.motion_cost, s.planner.motion_cost);
  EXPECT_TRUE(
      ScanSpec::parse("[object]\nmesh = \"torus\"\n[planner]\nmotion_cost = true\n", "m.toml").planner.motion_cost);
  // The bracket's extension: 3 shorter exposures by default, fewer where the bracket leaves no
  // room under the 15 frames a bracket may take; more is refused at its key.
  EXPECT_EQ(d.capture.extend, s.capture.extend);
  EXPECT_EQ(d.capture.extend, 3);
  EXPECT_EQ(ScanSpec::parse("[object]\nmesh = \"torus\"\n[capture]\nhdr_frames = 13\n", "x.toml").capture.extend, 2);
  try {
    ScanSpec::parse("[object]\nmesh = \"torus\"\n[capture]\nhdr_frames = 13\nhdr_extend = 3\n", "x.toml");
    FAIL() << "13 frames and 3 more accepted";
  } catch (const gonio::base::ConfigError& e) {
    EXPECT_STREQ(e.what(), "x.toml:5: capture.hdr_extend: 3 is out of range [0, 2]");
  }
  EXPECT_EQ(d.capture.step, s.capture.step);
  EXPECT_EQ(d.object.units, gonio::geometry::LengthUnit::mm);
  EXPECT_EQ(d.object.offset, s.object.offset);
  EXPECT_EQ(d.object.offset, Eigen::Vector3d::Zero());
  const ScanSpec placed = ScanSpec::parse("[object]\nmesh = \"torus\"\noffset_mm = [12, -3.5, 4]\n", "p.toml");
  EXPECT_LT((placed.object.offset - Eigen::Vector3d(0.012, -0.0035, 0.004)).norm(), 1e-15);
}

TEST(ScanSpec, RefusesBadSpecsNamingFileLineAndKey) {
  EXPECT_TRUE(Contains(refusal("[object]\nmesh = \"torus\"\ncolour = 3\n"), "s.toml:3: object.colour: unknown key"));
  EXPECT_TRUE(Contains(refusal("[object]\nunits = \"mm\"\n"), "s.toml:1: object.mesh: missing"));
  EXPECT_TRUE(Contains(refusal("[object]\nmesh = \"torus\"\nunits = \"furlong\"\n"),
                       "s.toml:3: object.units: must be mm, cm, m or in, not 'furlong'"));
  EXPECT_TRUE(Contains(refusal("[object]\nmesh = \"torus\"\n[planner]\nnorm = \"3\"\n"),
                       "s.toml:4: planner.norm: must be 2 or frob, not '3'"));
  EXPECT_TRUE(Contains(refusal("[object]\nmesh = \"torus\"\n[budget]\nviews = -1\n"),
                       "s.toml:4: budget.views: -1 is out of range [1, 10000]"));
  EXPECT_TRUE(Contains(refusal("[object]\nmesh = \"torus\"\n[planner]\nbeta = [0.3, -0.8, 0.8]\n"), "planner.beta"));
  EXPECT_TRUE(Contains(refusal("[object]\nmesh = \"torus\"\n[[view]]\ncamera = [1, 0, 0]\nlight = [0, 1, 0]\n"),
                       "given views need strategy = \"views\""));
  EXPECT_TRUE(Contains(refusal("[object]\nmesh = \"torus\"\n[planner]\nstrategy = \"views\"\n"),
                       "strategy \"views\" needs [[view]] entries"));
  EXPECT_TRUE(
      Contains(refusal("[object]\nmesh = \"torus\"\n[planner]\nstrategy = \"views\"\n[[view]]\ncamera = [0, 0, 0]\n"
                       "light = [0, 1, 0]\n"),
               "s.toml:6: view[1].camera: must not be zero"));
  EXPECT_TRUE(Contains(refusal("[object\nmesh = 1\n"), "s.toml:1:"));
  EXPECT_TRUE(Contains(refusal("[object]\nmesh = \"torus\"\noffset_mm = [1, 2]\n"),
                       "s.toml:3: object.offset_mm: takes x, y, z"));
  EXPECT_TRUE(Contains(refusal("[object]\nmesh = \"torus\"\noffset_mm = [1, 2, 1e9]\n"), "object.offset_mm"));
}

TEST(ScanSpec, ListedViewsAreDirectionsAndBoundTheBudget) {
  const ScanSpec s = ScanSpec::parse(
      "[object]\nmesh = \"sphere\"\nradius_mm = 50\n[planner]\nstrategy = \"views\"\n"
      "[[view]]\ncamera = [2, 0, 0]\nlight = [0, 0, 3]\n[[view]]\ncamera = [0, 1, 1]\nlight = [1, 0, 1]\n",
      "v.toml");
  ASSERT_EQ(s.views.size(), 2u);
  EXPECT_EQ(s.budget.views, 2);
  EXPECT_NEAR((s.views[0].camera - Eigen::Vector3d(1, 0, 0)).norm(), 0, 1e-15);
  EXPECT_NEAR(s.views[1].light.norm(), 1, 1e-15);
}

TEST(ScanSpec, ARelativeMeshIsNamedAsFoundInTheAcceptedSpec) {
  const ScanSpec s = ScanSpec::parse("[object]\nmesh = \"meshes/duck.obj\"\n", "/lab/scans/duck.toml", "/lab/scans");
  EXPECT_EQ(s.object.mesh, "/lab/scans/meshes/duck.obj");
  // What the journal keeps reads back to the same mesh from anywhere.
  EXPECT_EQ(ScanSpec::parse(s.text, "journal").object.mesh, "/lab/scans/meshes/duck.obj");
}

TEST(DaemonConfig, TheBundledFileLoadsAndBadKeysAreRefused) {
  const DaemonConfig c = DaemonConfig::load(std::string(GONIO_SOURCE_DIR) + "/config/goniod.toml");
  EXPECT_TRUE(c.rig.empty());
  EXPECT_TRUE(c.state_dir.empty());
  EXPECT_EQ(c.evaluator, planner::EvaluatorKind::automatic);
  EXPECT_EQ(c.log_level, "info");
  EXPECT_EQ(DaemonConfig::parse("rig = \"lab.toml\"\n", "g.toml", "/etc/gonio").rig, "/etc/gonio/lab.toml");
  try {
    DaemonConfig::parse("rig = \"a\"\nevaluator = \"tpu\"\n", "g.toml");
    FAIL();
  } catch (const base::ConfigError& e) {
    EXPECT_TRUE(Contains(e.what(), "g.toml:2: evaluator: must be cpu, gpu or auto, not 'tpu'")) << e.what();
  }
  for (auto load :
       {+[] { DaemonConfig::load("/no/such/goniod.toml"); }, +[] { ScanSpec::load("/no/such/goniod.toml"); },
        +[] { drivers::RigConfig::load("/no/such/goniod.toml"); }}) {
    try {
      load();
      FAIL() << "read a file that does not exist";
    } catch (const base::ConfigError& e) {
      EXPECT_TRUE(Contains(e.what(), "cannot read the ")) << e.what();
      EXPECT_TRUE(Contains(e.what(), " '/no/such/goniod.toml'")) << e.what();
    }
  }
  try {
    DaemonConfig::parse("port = 8080\n", "g.toml");
    FAIL();
  } catch (const base::ConfigError& e) {
    EXPECT_TRUE(Contains(e.what(), "g.toml:1: port: unknown key")) << e.what();
  }
}

}  // namespace
}  // namespace gonio::daemon

// The mesh the placement varies is the one the scan uses: at any turn, as large as load_object
// says, whether the spec gives its size or its file's units do.
TEST(Placement, TheMeshAtATurnIsTheScansOwn) {
  for (double radius : {0.0, 0.15}) {
    gonio::geometry::ObjectSpec spec;
    spec.mesh = GONIO_TEST_DATA_DIR "/duck.obj";
    spec.units = gonio::geometry::LengthUnit::cm;
    spec.up = gonio::geometry::UpAxis::y;
    spec.radius = radius;
    const auto mesh_at_turn = gonio::rig::mesh_at_turn(spec);
    for (double turn : {0.0, 0.7, -2.0}) {
      spec.turn = turn;
      const gonio::geometry::LoadedObject loaded = gonio::geometry::load_object(spec);
      const gonio::geometry::Mesh m = mesh_at_turn(turn);
      double extent = 0.0;
      for (const auto& p : m.positions) extent = std::max(extent, p.norm());
      EXPECT_NEAR(extent, loaded.radius, 1e-12 * loaded.radius) << radius << " " << turn;
      gonio::geometry::Mesh turned = loaded.mesh;
      gonio::geometry::normalise_to_unit_sphere(turned);
      ASSERT_EQ(turned.positions.size(), m.positions.size());
      EXPECT_LT((turned.positions[7] * loaded.radius - m.positions[7]).norm(), 1e-12) << radius << " " << turn;
    }
  }
}

// The calibration's light stands the asked separation from the camera at any elevation.
TEST(Placement, TheLightStandsTheSeparationApartAtAnyElevation) {
  auto along = [](double a, double e) {
    return Eigen::Vector3d(std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e));
  };
  for (double e : {0.0, 0.26, 0.70, 1.2})
    for (double sep : {0.05, 0.2, 0.35}) {
      const double d = gonio::rig::azimuth_apart(sep, e);
      ASSERT_TRUE(std::isfinite(d)) << e << " " << sep;
      EXPECT_NEAR(std::acos(along(0.3, e).dot(along(0.3 + d, e))), sep, 1e-9) << e << " " << sep;
    }
  EXPECT_TRUE(std::isnan(gonio::rig::azimuth_apart(0.5, 1.5)));  // near the pole nothing is 29 degrees away at 86
}

// The scale is the weighted median of value x pi / albedo; views that disagree are reported.
TEST(Radiometry, TheScaleIsTheWeightedMedianOfEverySample) {
  using gonio::fit::Sample;
  auto view = [](std::initializer_list<std::pair<float, float>> values) {
    std::vector<Sample> v;
    for (auto [value, weight] : values) {
      Sample s;
      s.value[0] = value;
      s.weight = weight;
      v.push_back(s);
    }
    return v;
  };
  const double albedo = 0.5, k = albedo / std::numbers::pi;  // value = scale * albedo / pi
  const auto c = gonio::fit::radiometric_scale(
      {view({{float(100 * k), 1}, {float(101 * k), 1}, {float(1000 * k), 0.1f}}), view({{float(100.5 * k), 2}})}, 1,
      albedo);
  EXPECT_NEAR(c.counts_per_radiance, 100.5, 1e-3);
  ASSERT_EQ(c.per_view.size(), 2u);
  EXPECT_NEAR(c.per_view[0], 101.0, 1e-3);  // 1 of the weight 2.1 lies at 100: less than half
  EXPECT_EQ(c.samples, 4u);
  EXPECT_EQ(c.warning, "");
  const auto apart =
      gonio::fit::radiometric_scale({view({{float(100 * k), 1}}), view({{float(110 * k), 1}})}, 1, albedo);
  EXPECT_EQ(apart.warning,
            "the views disagree by 10.0 % (100 to 110): is the reference diffuse, and where its [object] says?");
  // A colour camera: each channel's own scale, and the balance of the three to the median.
  std::vector<Sample> colour;
  for (float w : {1.0f, 1.0f, 1.0f}) {
    Sample s;
    s.value[0] = static_cast<float>(45 * k);
    s.value[1] = static_cast<float>(100 * k);
    s.value[2] = static_cast<float>(70 * k);
    s.weight = w;
    colour.push_back(s);
  }
  const auto rgb = gonio::fit::radiometric_scale({colour}, 3, albedo);
  EXPECT_NEAR(rgb.counts_per_radiance, 70.0, 1e-3);
  const auto balance = rgb.channel_balance();
  EXPECT_NEAR(balance[0], 45.0 / 70, 1e-5);
  EXPECT_NEAR(balance[1], 100.0 / 70, 1e-5);
  EXPECT_NEAR(balance[2], 1.0, 1e-5);
  EXPECT_EQ(c.channel_balance(), (std::array<double, 3>{1.0, 1.0, 1.0}));  // mono
  EXPECT_THROW(gonio::fit::radiometric_scale({view({{1.0f, 1}})}, 1, 0.0), std::invalid_argument);
  EXPECT_THROW(gonio::fit::radiometric_scale({view({{1.0f, 1}})}, 1, 1.2), std::invalid_argument);
  EXPECT_THROW(gonio::fit::radiometric_scale({{}, {}}, 1, 0.5), std::invalid_argument);
}
