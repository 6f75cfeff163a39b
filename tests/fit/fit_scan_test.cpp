// The closed loop in simulation, where the truth is known: a planned scan of the simulated rig
// (real Modbus on loopback, the virtual camera and lamp), each view resampled and the SVBRDF
// refitted as goniod does, then the fit compared with the scene's ground-truth material — its
// diffuse colour per texel, and held-out views (positions the scan never took) re-rendered from
// the fitted maps against the virtual camera's noiseless truth.

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <optional>
#include <ostream>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "../gl_support.h"
#include "gonio/daemon/reconstruction.h"
#include "gonio/daemon/scan_engine.h"
#include "gonio/gpu/context.h"
#include "gonio/gpu/renderer.h"
#include "gonio/rig/placement_calibration.h"
#include "gonio/rig/radiometry_calibration.h"
#include "gonio/sim/in_process.h"
#include "gonio/sim/materials.h"
#include "gonio/sim/scene.h"
#include "gonio/sim/virtual_camera.h"

namespace gonio::daemon {
namespace {

namespace fs = std::filesystem;
namespace gd = gonio::drivers;
namespace gp = gonio::planner;

struct Figures {
  std::size_t fitted = 0, texels = 0;
  double rho_median = 0, rho_p90 = 0;  // relative errors of rho_d over fitted texels
  double rerender = 0;                 // held-out RMSE / mean radiance, on fitted texels' pixels
  double held_out_fitted = 0;          // the share of held-out lit pixels on fitted texels
  double rerender_all = 0;             // on every valid pixel, unfitted texels at the prior beta
  double floor = 0;                    // the truth's own parameters in the fit's atlas, on the same pixels
  double rerender_interior = 0;        // on fitted texels' pixels away from a material boundary
  double interior = 0;                 // the share of those pixels that is
};

// Held-out views: camera and light directions the planner did not choose (checked below).
const std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>>& held_out() {
  static const std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> v = {
      {{0.45, -0.35, 0.20}, {-0.15, -0.45, 0.40}},
      {{-0.30, 0.40, 0.30}, {0.35, 0.40, 0.25}},
      {{0.10, 0.50, -0.15}, {0.50, 0.10, 0.30}}};
  return v;
}

struct Scan {
  std::string material;
  int views = 12;
  std::string strategy = "planner";
  bool feedback = true;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();    // where the object stands off the rig's centre, metres
  std::optional<Eigen::Vector3d> told = std::nullopt;  // what the scan's spec says of it (default: the truth)
};

Figures scan_and_fit(const Scan& s, std::vector<Eigen::Vector3d>* cameras = nullptr) {
  const std::string& material = s.material;
  const int views = s.views;
  const fs::path state = fs::temp_directory_path() / ("fit_scan_test-" + material + "-" + std::to_string(::getpid()));
  fs::remove_all(state);
  gd::RigConfig rig = gd::RigConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  sim::SimConfig simc = sim::SimConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  simc.scene.material = std::make_shared<const sim::SceneMaterial>(sim::SceneMaterial::named(material));
  simc.scene.offset = s.offset;
  const Eigen::Vector3d told = s.told.value_or(s.offset);
  Figures f;
  ReconstructionOptions ro;
  ro.atlas = 128;
  std::string id;
  {
    sim::InProcessSim sim(rig, simc, 40.0);
    EngineOptions o;
    o.state_dir = state;
    o.processor = make_fit_processor(state, ro);
    ScanEngine engine(std::make_unique<rig::Rig>(sim.rig(), sim.devices()), std::move(o));
    std::ostringstream spec;
    spec << "[object]\nmesh = \"torus\"\nradius_mm = " << simc.scene.radius * 1000 << "\noffset_mm = ["
         << told.x() * 1e3 << ", " << told.y() * 1e3 << ", " << told.z() * 1e3 << "]"
         << "\n[planner]\nseed = " << (getenv("GONIO_FIT_SEED") ? getenv("GONIO_FIT_SEED") : "1")
         << "\natlas = 48\nsphere_points = 24\nrefine_evaluations = 20\nstrategy = \"" << s.strategy
         << "\"\nfeedback = " << (s.feedback ? "true" : "false") << "\n[budget]\nviews = " << views << "\n";
    id = engine.create(spec.str());
    engine.start(id);
    engine.wait_idle();
    const ScanInfo info = engine.info(id);
    EXPECT_EQ(info.state, ScanState::completed) << info.message;
    EXPECT_EQ(info.views_done, views);
    if (cameras)
      for (const auto& v : engine.views(id))
        cameras->push_back(
            Eigen::Vector3d(v.record.at("camera")[0], v.record.at("camera")[1], v.record.at("camera")[2]));
  }
  const fs::path scan_dir = state / "scans" / id;
  Reconstruction r(ScanSpec::load(scan_dir / "scan.toml"), scan_dir, ro);
  EXPECT_EQ(r.add_views(), 0) << "every view was sampled as it was committed";
  EXPECT_EQ(r.sampled_views().size(), static_cast<std::size_t>(views));
  const fit::SvbrdfFit& fit = r.refit();
  for (const auto& k : fit.clusters)
    std::printf("  cluster: %zu texels, rho_d %.4f, lobes (c_xy, c_z, N) %s%s\n", k.texels, k.diffuse[0],
                fit::describe(k.lobes).c_str(), k.lost ? " (lost its highlight)" : "");
  const gp::PreparedObject& obj = r.object();
  for (const char* file : {"svbrdf.exr", "diffuse.png", "fitted.png", "object.obj", "object.mtl", "report.json",
                           "report.png", "samples.bin"})
    EXPECT_TRUE(fs::exists(r.fit_dir() / file)) << file;
  {
    // The report: each view's samples as the fit renders them, and its plot (a PNG, three panels).
    std::ifstream in(r.fit_dir() / "report.json");
    const nlohmann::json report = nlohmann::json::parse(in);
    EXPECT_EQ(report.at("views").size(), static_cast<std::size_t>(views));
    EXPECT_EQ(report.at("clusters").size(), fit.clusters.size());
    for (const auto& k : report.at("clusters")) {  // every cluster says where its fit began
      EXPECT_GE(k.at("start").at("N").get<double>(), 1.0) << k;
      EXPECT_TRUE(k.at("lost").is_boolean()) << k;
    }
    for (const auto& v : report.at("views")) {
      EXPECT_GT(v.value("residual", 0.0), 0.0) << v;
      EXPECT_LT(v.value("residual", 0.0), 2.0) << v;
    }
    std::ifstream png(r.fit_dir() / "report.png", std::ios::binary);
    unsigned char head[24] = {};
    png.read(reinterpret_cast<char*>(head), sizeof head);
    EXPECT_EQ(std::string(reinterpret_cast<char*>(head) + 1, 3), "PNG");
    EXPECT_EQ(head[16] << 24 | head[17] << 16 | head[18] << 8 | head[19], 640) << "width";
    EXPECT_EQ(head[20] << 24 | head[21] << 16 | head[22] << 8 | head[23], 3 * 322) << "height: three panels";
  }

  const sim::SceneMaterial truth = sim::SceneMaterial::named(material);
  std::vector<double> rho_err;
  for (std::size_t i = 0; i < obj.atlas.texels.size(); ++i) {
    if (!fit.fitted_alone(i)) continue;
    const double want = (*truth.at(obj.atlas.texels[i].position).one_lobe())[0];
    rho_err.push_back(std::abs(fit.rho(i, 0) / want - 1));
  }
  f.fitted = rho_err.size();
  f.texels = obj.atlas.texels.size();
  std::sort(rho_err.begin(), rho_err.end());
  if (!rho_err.empty()) {
    f.rho_median = rho_err[rho_err.size() / 2];
    f.rho_p90 = rho_err[rho_err.size() * 9 / 10];
  }

  // Held-out views: the truth first (the scene's GL context), then the fitted maps.
  const int W = rig.camera.width, H = rig.camera.height;
  std::vector<std::vector<float>> truth_images;
  {
    sim::Scene scene(simc);
    for (const auto& [c, l] : held_out()) {
      gd::RigPose pose;
      pose.camera_in_object = c;
      pose.light_in_object = l;
      truth_images.push_back(scene.radiance(pose, 1.0, W, H));
    }
  }
  const int R = obj.atlas.resolution;
  std::vector<float> maps(static_cast<std::size_t>(R) * R * 4, 0.0f);
  const auto beta = fit.planner_beta(std::vector<double>(gp::kPaperBeta, gp::kPaperBeta + 4));
  for (std::size_t i = 0; i < obj.atlas.texels.size(); ++i)
    for (int k = 0; k < 4; ++k)
      maps[(static_cast<std::size_t>(obj.atlas.texels[i].y) * R + obj.atlas.texels[i].x) * 4 + k] =
          static_cast<float>(beta[4 * i + k]);
  // Which pixels show fitted texels: the same scene, white where fitted, black elsewhere.
  std::vector<float> fitted_mask(maps.size(), 0.0f);
  for (std::size_t i = 0; i < obj.atlas.texels.size(); ++i)
    fitted_mask[(static_cast<std::size_t>(obj.atlas.texels[i].y) * R + obj.atlas.texels[i].x) * 4 +
                3] = 1.0f,
                fitted_mask[(static_cast<std::size_t>(obj.atlas.texels[i].y) * R + obj.atlas.texels[i].x) * 4] =
                    fit.fitted_alone(i) ? 1.0f : 0.0f;
  // The truth's parameters in the fit's own atlas re-render what a perfect fit at this
  // resolution would: the comparison's floor.
  const std::vector<float> truth_maps = sim::parameter_map(obj.atlas, truth);
  // Fitted texels within a texel and a half of a material boundary on the surface, where a
  // lookup blends across it: no map at this resolution holds the step.
  std::vector<float> interior_mask = fitted_mask;
  for (std::size_t i = 0; i < obj.atlas.texels.size(); ++i) {
    const geometry::Texel& t = obj.atlas.texels[i];
    const double reach = 1.5 * std::sqrt(t.area);
    const sim::Brdf* here = &truth.at(t.position);
    bool boundary = false;
    for (int k = 0; k < 8 && !boundary; ++k) {
      const double a = k * std::numbers::pi / 4;
      boundary = &truth.at(t.position + reach * (std::cos(a) * t.tangent + std::sin(a) * t.bitangent)) != here;
    }
    if (boundary) interior_mask[(static_cast<std::size_t>(t.y) * R + t.x) * 4] = 0.0f;
  }
  gpu::Renderer renderer(obj.mesh, obj.atlas);
  double se = 0, sum = 0;
  double se_floor = 0, se_interior = 0, sum_interior = 0;
  std::size_t n_interior = 0;
  std::size_t n = 0, bad = 0, seen = 0;
  double se_all = 0, sum_all = 0;  // every valid pixel, unfitted texels at the scan's prior
  const double Rm = simc.scene.radius;
  // The scan's bracket (5 exposures, x4 apart, around the rig's, extended by up to 3 shorter ones
  // while pixels saturate) saturates at this radiance.
  const sim::SensorModel sensor;
  const CaptureSpec capture;
  const double shortest = rig.camera.exposure / std::pow(capture.step, (capture.frames - 1) / 2.0 + capture.extend);
  const double saturation = sensor.full_well / (sensor.electrons_per_radiance_second * shortest);
  for (std::size_t v = 0; v < held_out().size(); ++v) {
    // The fitted object where the scan's spec put it (the truth's frame is the rig's).
    const Eigen::Vector3d shift = told / Rm;
    const auto cam = gpu::PinholeCamera::looking_at(held_out()[v].first / Rm, simc.camera_fov, W, H).relative_to(shift);
    const gpu::PointLight lamp{held_out()[v].second / Rm - shift, simc.lamp_intensity / (Rm * Rm)};
    renderer.set_parameters(fitted_mask);
    const auto mask = renderer.render(cam, lamp);
    renderer.set_parameters(interior_mask);
    const auto inside = renderer.render(cam, lamp);
    renderer.set_parameters(truth_maps);
    const auto best = renderer.render(cam, lamp);
    renderer.set_parameters(maps);
    const auto img = renderer.render(cam, lamp);
    for (std::size_t k = 0; k < img.radiance.size(); ++k) {
      // Valid pixels: lit, and below what saturates the bracket's shortest exposure.
      if (!img.object[k] || img.shadow[k] || !(truth_images[v][k] > 0) || truth_images[v][k] >= saturation) continue;
      ++seen;
      if (std::isfinite(img.radiance[k])) {
        se_all += std::pow(img.radiance[k] - truth_images[v][k], 2);
        sum_all += truth_images[v][k];
      }
      if (!(mask.radiance[k] > 0)) continue;
      if (!std::isfinite(img.radiance[k])) {
        ++bad;
        continue;
      }
      se += std::pow(img.radiance[k] - truth_images[v][k], 2);
      se_floor += std::pow(best.radiance[k] - truth_images[v][k], 2);
      sum += truth_images[v][k];
      ++n;
      // Every lookup of this pixel's point on texels away from a boundary.
      if (inside.radiance[k] >= mask.radiance[k] * (1 - 1e-5f)) {
        se_interior += std::pow(img.radiance[k] - truth_images[v][k], 2);
        sum_interior += truth_images[v][k];
        ++n_interior;
      }
    }
  }
  EXPECT_GT(n, 5000u);
  f.held_out_fitted = double(n) / std::max<std::size_t>(seen, 1);
  f.rerender_all = std::sqrt(se_all / std::max<std::size_t>(seen, 1)) / (sum_all / std::max<std::size_t>(seen, 1));
  EXPECT_EQ(bad, 0u) << "pixels the fitted maps render as not finite";
  f.rerender = std::sqrt(se / std::max<std::size_t>(n, 1)) / (sum / std::max<std::size_t>(n, 1));
  f.floor = std::sqrt(se_floor / std::max<std::size_t>(n, 1)) / (sum / std::max<std::size_t>(n, 1));
  f.rerender_interior = std::sqrt(se_interior / std::max<std::size_t>(n_interior, 1)) /
                        (sum_interior / std::max<std::size_t>(n_interior, 1));
  f.interior = double(n_interior) / std::max<std::size_t>(n, 1);
  std::printf(
      "%s: the truth in the fit's atlas re-renders %.4f; away from material boundaries (%.0f %% of the pixels) the fit "
      "re-renders %.4f\n",
      material.c_str(), f.floor, 100 * f.interior, f.rerender_interior);
  std::printf(
      "%s, %s%s, %d views: %zu of %zu texels fitted; rho_d error median %.4f, p90 %.4f; held-out re-render RMSE %.4f "
      "of the mean on %.0f %% of its pixels (%.4f on all)\n",
      material.c_str(), s.strategy.c_str(), s.feedback ? " with feedback" : "", views, f.fitted, f.texels, f.rho_median,
      f.rho_p90, f.rerender, 100 * f.held_out_fitted, f.rerender_all);
  std::error_code ec;
  fs::remove_all(state, ec);
  return f;
}

using gonio::test::have_gl;

// A material and the held-out re-render error its 12-view scan is held to: as measured (docs/fit.md),
// with a margin, to catch regressions. Every material is also held to the fit's
// aim: within 2 % away from material boundaries, and within 2 % of what its true parameters
// re-render in the fit's atlas (the random patches' borders run across its texels).
struct Case {
  const char* material;
  double rerender_bound;
};
void PrintTo(const Case& c, std::ostream* os) {
  *os << c.material << ", held-out bound " << c.rerender_bound;
}
class FitScan : public ::testing::TestWithParam<Case> {};

TEST_P(FitScan, PlannedScanRecoversTheGroundTruth) {
  if (!have_gl()) GTEST_SKIP() << "no GL context";
  const Figures f = scan_and_fit({GetParam().material});
  EXPECT_GT(f.fitted, f.texels * 4 / 10);  // 12 views see and light about half the torus's texels 3+ times
  EXPECT_LT(f.rho_median, 0.02);
  EXPECT_LT(f.rho_p90, 0.03);
  EXPECT_GT(f.held_out_fitted, 0.6);
  EXPECT_LT(f.rerender, GetParam().rerender_bound);
  EXPECT_LT(f.rerender_interior, 0.02);
  EXPECT_LT(f.rerender, f.floor + 0.02);
  EXPECT_GT(f.interior, 0.85);  // what lies away from the boundaries is most of what is compared
}

INSTANTIATE_TEST_SUITE_P(Materials, FitScan,
                         ::testing::Values(Case{"clay", 0.012}, Case{"paint", 0.008}, Case{"metal", 0.015},
                                           Case{"mixed", 0.022}, Case{"patches", 0.07}),
                         [](const auto& info) { return std::string(info.param.material); });

// The closed loop: paint scanned from the default beta (a broad lobe), once with each view planned
// for the fit so far and once for the default throughout. The plans differ once enough points
// are fitted (3 samples each); both fits are reported, the fed-back one held to no worse.
TEST(FitScanLoop, FeedbackPlansForTheMeasuredMaterial) {
  if (!have_gl()) GTEST_SKIP() << "no GL context";
  std::vector<Eigen::Vector3d> fed, fixed;
  const Figures a = scan_and_fit({"paint", 12, "planner", true}, &fed);
  const Figures b = scan_and_fit({"paint", 12, "planner", false}, &fixed);
  ASSERT_EQ(fed.size(), 12u);
  ASSERT_EQ(fixed.size(), 12u);
  EXPECT_EQ(fed[0], fixed[0]);
  EXPECT_EQ(fed[1], fixed[1]);
  int differ = 0, first = -1;
  for (std::size_t k = 2; k < fed.size(); ++k)
    if ((fed[k] - fixed[k]).norm() > 1e-6) {
      ++differ;
      if (first < 0) first = static_cast<int>(k);
    }
  std::printf("the plans differ at %d of 12 views, from view %d on\n", differ, first + 1);
  EXPECT_GE(differ, 1);
  EXPECT_LE(a.rerender, b.rerender * 1.25);
}

// Planned against fixed patterns of the same size: the held-out error after k views, and how
// many views each pattern needs to reach the planner's error at 12 (the paper's claim, end to
// end). Slow (some twenty scans): run with GONIO_FIT_BASELINES=1 (docs/fit.md).
TEST(FitScanLoop, PlannedAgainstBaselines) {
  if (!getenv("GONIO_FIT_BASELINES")) GTEST_SKIP() << "set GONIO_FIT_BASELINES=1";
  if (!have_gl()) GTEST_SKIP() << "no GL context";
  const std::string material = getenv("GONIO_FIT_MATERIAL") ? getenv("GONIO_FIT_MATERIAL") : "paint";
  std::map<std::pair<std::string, int>, double> error;  // over every valid pixel
  auto error_after = [&](const std::string& strategy, int k) {
    auto [it, fresh] = error.try_emplace({strategy, k}, 0.0);
    if (fresh) it->second = scan_and_fit({material, k, strategy, true}).rerender_all;
    return it->second;
  };
  for (int k : {8, 12, 20})
    for (const char* strategy : {"planner", "uniform", "random", "front"}) error_after(strategy, k);
  const double target = error_after("planner", 12);
  for (const char* strategy : {"uniform", "random", "front"}) {
    int needed = 0;
    for (int k = 12; k <= 30 && needed == 0; k += 2)
      if (error_after(strategy, k) <= target) needed = k;
    std::printf("%s reaches the planner's %.4f at 12 views after %s views\n", strategy, target,
                needed ? std::to_string(needed).c_str() : "more than 30");
    EXPECT_TRUE(needed == 0 || needed > 12) << strategy << " matched the planner with as many views";
  }
}

// The placement calibration on the simulated rig: the gantry photographs the object its
// scene puts off the rig's centre, and the mesh is matched to the silhouettes.
rig::PlacementCalibration measure_placement(const sim::SimConfig& simc, const geometry::ObjectSpec& object) {
  gd::RigConfig rig = gd::RigConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  sim::InProcessSim sim(rig, simc, 40.0);
  rig::Rig r(sim.rig(), sim.devices());
  r.gantry().connect();
  r.gantry().home();
  return rig::calibrate_placement(r, object);
}

constexpr double kDeg = std::numbers::pi / 180.0;

TEST(FitScanPlacement, TheRigFindsWhereTheDuckStands) {
  if (!have_gl()) GTEST_SKIP() << "no GL context";
  sim::SimConfig simc = sim::SimConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  simc.scene.mesh = GONIO_TEST_DATA_DIR "/duck.obj";
  simc.scene.up = geometry::UpAxis::y;
  simc.scene.material = std::make_shared<const sim::SceneMaterial>(sim::SceneMaterial::named("clay"));
  simc.scene.turn = 25 * kDeg;
  simc.scene.offset = Eigen::Vector3d(0.014, -0.009, 0.006);
  geometry::ObjectSpec duck;  // as a user first describes it: upright, centred, not turned
  duck.mesh = simc.scene.mesh;
  duck.up = geometry::UpAxis::y;
  duck.radius = simc.scene.radius;
  const rig::PlacementCalibration c = measure_placement(simc, duck);
  const fit::Placement& p = c.placement;
  std::printf("duck: offset (%.2f, %.2f, %.2f) mm, turn %.2f deg, %.2f %% of the silhouettes disagree\n",
              p.offset.x() * 1e3, p.offset.y() * 1e3, p.offset.z() * 1e3, p.turn / kDeg, 100 * p.disagreement);
  EXPECT_EQ(c.views.size(), 8u);
  EXPECT_TRUE(c.skipped.empty());
  EXPECT_TRUE(p.turn_determined);
  EXPECT_LT((p.offset - simc.scene.offset).norm(), 1e-3) << p.offset.transpose();
  EXPECT_NEAR(p.turn, simc.scene.turn, 1 * kDeg);
  EXPECT_LT(p.disagreement, 0.05);  // cast shadows and the darkest limb: about 3 %
  EXPECT_EQ(c.warning, "");
}

// A spec that gives the object the wrong size cannot be placed, and says so.
TEST(FitScanPlacement, AMeshOfTheWrongSizeIsReported) {
  if (!have_gl()) GTEST_SKIP() << "no GL context";
  sim::SimConfig simc = sim::SimConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  geometry::ObjectSpec torus;
  torus.mesh = "torus";
  torus.radius = simc.scene.radius * 0.8;
  const rig::PlacementCalibration c = measure_placement(simc, torus);
  EXPECT_GT(c.placement.disagreement, 0.15);
  EXPECT_NE(
      c.warning.find(
          "disagree with the mesh's at its best placement: check the mesh, its size (radius_mm, units) and up axis"),
      std::string::npos)
      << c.warning;
}

// A torus standing 18 mm off the rig's centre: scanned with its measured placement it fits as
// the centred one does; scanned as if centred, it does not.
TEST(FitScanPlacement, AnObjectOffCentreFitsOnceItsPlacementIsMeasured) {
  if (!have_gl()) GTEST_SKIP() << "no GL context";
  sim::SimConfig simc = sim::SimConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  simc.scene.material = std::make_shared<const sim::SceneMaterial>(sim::SceneMaterial::named("clay"));
  simc.scene.offset = Eigen::Vector3d(0.012, -0.010, 0.008);
  geometry::ObjectSpec torus;
  torus.mesh = "torus";
  torus.radius = simc.scene.radius;
  const rig::PlacementCalibration c = measure_placement(simc, torus);
  const fit::Placement& p = c.placement;
  std::printf("torus: offset (%.2f, %.2f, %.2f) mm, %.2f %% of the silhouettes disagree\n", p.offset.x() * 1e3,
              p.offset.y() * 1e3, p.offset.z() * 1e3, 100 * p.disagreement);
  EXPECT_FALSE(p.turn_determined) << "a torus looks the same at any turn";
  EXPECT_EQ(p.turn, 0.0);
  EXPECT_LT((p.offset - simc.scene.offset).norm(), 1e-3) << p.offset.transpose();

  Scan measured{"clay"};
  measured.offset = simc.scene.offset;
  measured.told = p.offset;
  const Figures placed = scan_and_fit(measured);
  Scan centred = measured;
  centred.told = Eigen::Vector3d::Zero();
  const Figures unplaced = scan_and_fit(centred);
  std::printf("off-centre clay: held-out %.4f with the measured placement, %.4f as if centred\n", placed.rerender,
              unplaced.rerender);
  EXPECT_LT(placed.rho_median, 0.02);
  EXPECT_LT(placed.rerender, 0.02);
  EXPECT_GT(unplaced.rerender, 2 * placed.rerender);
}

// The camera's radiometric scale from a diffuse reference: the simulated camera's own, which it
// knows exactly, found again from photographs of a matte torus of known albedo standing off
// the rig's centre.
fit::RadiometryCalibration measure_radiometry(const sim::SimConfig& simc, const geometry::ObjectSpec& reference,
                                              double albedo, double* truth) {
  gd::RigConfig rig = gd::RigConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  sim::InProcessSim sim(rig, simc, 40.0);
  rig::Rig r(sim.rig(), sim.devices());
  r.gantry().connect();
  r.gantry().home();
  r.open_devices();
  *truth = r.calibration()->counts_per_radiance;
  return rig::calibrate_radiometry(r, reference, albedo);
}

TEST(FitScanRadiometry, ADiffuseReferenceGivesTheCamerasScale) {
  if (!have_gl()) GTEST_SKIP() << "no GL context";
  sim::SimConfig simc = sim::SimConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  simc.scene.material = std::make_shared<const sim::SceneMaterial>(
      sim::SceneMaterial::numbers({0.25, 0.0, 0.0, 1.0}));  // Lambertian: rho_d = albedo / pi
  simc.scene.offset = Eigen::Vector3d(0.006, 0.004, -0.003);
  geometry::ObjectSpec reference;
  reference.mesh = "torus";
  reference.radius = simc.scene.radius;
  reference.offset = simc.scene.offset;
  double truth = 0;
  const fit::RadiometryCalibration c = measure_radiometry(simc, reference, 0.25 * std::numbers::pi, &truth);
  std::printf("counts per radiance %.6g against the camera's %.6g (%+.3f %%); views %.6g to %.6g; %zu samples\n",
              c.counts_per_radiance, truth, 100 * (c.counts_per_radiance / truth - 1),
              *std::min_element(c.per_view.begin(), c.per_view.end()),
              *std::max_element(c.per_view.begin(), c.per_view.end()), c.samples);
  EXPECT_EQ(c.per_view.size(), 6u);
  EXPECT_TRUE(c.skipped.empty()) << c.skipped.front();
  EXPECT_NEAR(c.counts_per_radiance / truth, 1.0, 0.01);
  for (double v : c.per_view) EXPECT_NEAR(v / truth, 1.0, 0.02);
  EXPECT_EQ(c.warning, "");
  EXPECT_GT(c.samples, 5000u);
}

// A reference that stands 15 mm from where its spec says: each view's samples take other
// pixels and normals, the views disagree by several per cent, and the calibration says so. (A
// glossy one of the right albedo does not matter: the median passes over its highlights.)
TEST(FitScanRadiometry, AReferenceNotWhereItsSpecSaysIsReported) {
  if (!have_gl()) GTEST_SKIP() << "no GL context";
  sim::SimConfig simc = sim::SimConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  simc.scene.material = std::make_shared<const sim::SceneMaterial>(sim::SceneMaterial::named("paint"));
  geometry::ObjectSpec reference;
  reference.mesh = "torus";
  reference.radius = simc.scene.radius;
  double truth = 0;
  const fit::RadiometryCalibration right = measure_radiometry(simc, reference, 0.20 * std::numbers::pi, &truth);
  EXPECT_NEAR(right.counts_per_radiance / truth, 1.0, 0.01);
  EXPECT_EQ(right.warning, "");
  reference.offset = Eigen::Vector3d(0.015, 0, 0);
  const fit::RadiometryCalibration wrong = measure_radiometry(simc, reference, 0.20 * std::numbers::pi, &truth);
  EXPECT_NE(wrong.warning.find("the views disagree by"), std::string::npos) << wrong.warning;
  EXPECT_NE(wrong.warning.find("is the reference diffuse, and where its [object] says?"), std::string::npos)
      << wrong.warning;
}

}  // namespace
}  // namespace gonio::daemon
