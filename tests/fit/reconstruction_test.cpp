// A scan's reconstruction against broken input: every problem named (the view, the file), nothing
// captured lost, no NaN written; and a torn sample file taken up again.

#include "gonio/daemon/reconstruction.h"
#include "gonio/fit/report_plot.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numeric>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "gonio/fit/image_files.h"
#include "gonio/gpu/context.h"
#include "gonio/sim/in_process.h"

namespace gonio::daemon {
namespace {

namespace fs = std::filesystem;

bool Contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// A 4-view scan of the simulated torus, fitted by nothing yet; copied afresh for each test.
const fs::path& scanned() {
  static const fs::path dir = [] {
    const fs::path state = fs::temp_directory_path() / ("reconstruction_test-" + std::to_string(::getpid()));
    fs::remove_all(state);
    sim::InProcessSim sim(GONIO_SOURCE_DIR "/config/sim.toml", 40.0);
    EngineOptions o;
    o.state_dir = state;
    ScanEngine engine(std::make_unique<rig::Rig>(sim.rig(), sim.devices()), std::move(o));
    const std::string id = engine.create(
        "[object]\nmesh = \"torus\"\nradius_mm = 120\n[planner]\natlas = 32\nfeedback = false\n"
        "sphere_points = 12\nrefine_evaluations = 0\n[budget]\nviews = 4\n");
    engine.start(id);
    engine.wait_idle();
    return state / "scans" / id;
  }();
  return dir;
}

struct Copy {
  fs::path dir;
  Copy() {
    static int serial = 0;
    dir = fs::temp_directory_path() /
          ("reconstruction_test-copy-" + std::to_string(::getpid()) + "-" + std::to_string(serial++));
    fs::remove_all(dir);
    fs::copy(scanned(), dir, fs::copy_options::recursive);
  }
  ~Copy() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
  fs::path view(int k) const {
    char name[8];
    std::snprintf(name, sizeof name, "%04d", k);
    return dir / "views" / name;
  }
  Reconstruction open() const {
    ReconstructionOptions o;
    o.atlas = 64;
    return Reconstruction(ScanSpec::load(dir / "scan.toml"), dir, o);
  }
};

#define REQUIRE_GL()                               \
  try {                                            \
    gpu::GlContext::create();                      \
  } catch (const gpu::GpuError& e) {               \
    GTEST_SKIP() << "no GL context: " << e.what(); \
  }

std::string error_of(Reconstruction& r, int view) {
  try {
    r.add_view(view);
  } catch (const ReconstructionError& e) {
    return e.what();
  }
  return "no error";
}

// The report's plot: each panel draws its lines in their colours on its own axes.
TEST(ReportPlot, DrawsEachSeriesInItsPanel) {
  const fs::path file = fs::temp_directory_path() / ("report_plot_test-" + std::to_string(::getpid()) + ".png");
  const std::vector<double> rising = {0.1, 0.3, 0.5, 0.7, 0.9}, falling = {0.9, 0.6, 0.4, 0.2, 0.1};
  fit::write_report_png(file.string(), {{"two lines", {rising, falling}, 0.0, 1.0},
                                        {"one line, its own range", {{3, 5, 4, 8, 6}}, std::nan(""), std::nan("")}});
  const cv::Mat img = cv::imread(file.string(), cv::IMREAD_COLOR);
  fs::remove(file);
  ASSERT_EQ(img.cols, 640);
  ASSERT_EQ(img.rows, 2 * 322);
  // Pixels of a colour (BGR) in a panel.
  auto count = [&](int panel, cv::Scalar bgr) {
    cv::Mat hit;
    cv::inRange(img(cv::Rect(0, panel * 322, 640, 322)), bgr, bgr, hit);
    return cv::countNonZero(hit);
  };
  const cv::Scalar first(40, 40, 40), second(200, 80, 30);
  EXPECT_GT(count(0, first), 300) << "the first line";
  EXPECT_GT(count(0, second), 300) << "the second line";
  EXPECT_GT(count(1, first), 300) << "the second panel's line";
  EXPECT_EQ(count(1, second), 0) << "a line in a panel that has none";
  // The rising line climbs: its pixels in the left fifth lie lower (larger rows) than in the right fifth.
  cv::Mat hit;
  cv::inRange(img(cv::Rect(0, 0, 640, 322)), first, first, hit);
  double left = 0, right = 0;
  int nl = 0, nr = 0;
  for (int y = 0; y < hit.rows; ++y)
    for (int x = 0; x < hit.cols; ++x)
      if (hit.at<std::uint8_t>(y, x)) {
        if (x < 128) left += y, ++nl;
        if (x >= 512) right += y, ++nr;
      }
  ASSERT_GT(nl, 0);
  ASSERT_GT(nr, 0);
  EXPECT_GT(left / nl, right / nr + 100);
}

TEST(Reconstruction, NamesTheViewAndTheFileOfEachProblem) {
  REQUIRE_GL();
  Copy c;
  fs::remove(c.view(0) / "radiance.exr");
  std::ofstream(c.view(1) / "radiance.exr") << "not an EXR";
  nlohmann::json meta = nlohmann::json::parse(std::ifstream(c.view(2) / "view.json"));
  meta.erase("calibration");
  std::ofstream(c.view(2) / "view.json") << meta.dump();
  meta = nlohmann::json::parse(std::ifstream(c.view(3) / "view.json"));
  meta["light_w_sr"] = 0;
  std::ofstream(c.view(3) / "view.json") << meta.dump();
  Reconstruction r = c.open();
  const std::string e0 = error_of(r, 0), e1 = error_of(r, 1), e2 = error_of(r, 2), e3 = error_of(r, 3);
  EXPECT_TRUE(Contains(e0, "view 0 of ") && Contains(e0, "0000/radiance.exr")) << e0;
  EXPECT_TRUE(Contains(e1, "view 1 of ") && Contains(e1, "0001/radiance.exr")) << e1;
  EXPECT_TRUE(Contains(e2, "view 2 of ") && Contains(e2, "no camera calibration")) << e2;
  EXPECT_TRUE(Contains(e3, "view 3 of ") && Contains(e3, "intensity_w_sr")) << e3;
  EXPECT_TRUE(r.sampled_views().empty());
  EXPECT_THROW(r.refit(), ReconstructionError);      // nothing to fit
  EXPECT_TRUE(fs::exists(c.view(1) / "lit_0.png"));  // the frames stay
}

TEST(Reconstruction, AViewWithNoValidSampleIsKeptAndTheFitHasNoNaN) {
  REQUIRE_GL();
  Copy c;
  // View 0's frame all invalid (every pixel saturated, say).
  fit::ExrImage img = fit::read_exr((c.view(0) / "radiance.exr").string());
  std::vector<std::pair<std::string, const float*>> planes;
  for (auto& [name, v] : img.channels) {
    if (name == "valid") std::fill(v.begin(), v.end(), 0.0f);
    planes.emplace_back(name, v.data());
  }
  fit::write_exr((c.view(0) / "radiance.exr").string(), img.width, img.height, planes);
  Reconstruction r = c.open();
  EXPECT_EQ(r.add_view(0).samples, 0u);
  EXPECT_EQ(r.add_views(), 3);
  EXPECT_EQ(r.sampled_views(), (std::vector<int>{0, 1, 2, 3}));
  const auto& fit = r.refit();
  EXPECT_GT(fit.fitted(), 100u);
  for (std::size_t i = 0; i < fit.texels(); ++i) {
    if (!fit.is_fitted(i)) continue;
    for (double b : fit.beta(i)) ASSERT_TRUE(std::isfinite(b)) << i;
  }
  const fit::ExrImage maps = fit::read_exr((r.fit_dir() / "svbrdf.exr").string());
  for (const auto& [name, v] : maps.channels)
    for (float x : v) ASSERT_TRUE(std::isfinite(x)) << name;
}

TEST(Reconstruction, TakesUpATornSampleFileAndABrokenOne) {
  REQUIRE_GL();
  Copy c;
  std::size_t samples_at_4 = 0;
  {
    Reconstruction r = c.open();
    r.add_views();
    const auto& n = r.refit().samples;
    samples_at_4 = static_cast<std::size_t>(std::accumulate(n.begin(), n.end(), 0));
  }
  const fs::path file = c.dir / "fit" / "64" / "samples.bin";
  fs::resize_file(file, fs::file_size(file) - 100);  // a crash in the last append
  {
    Reconstruction r = c.open();
    EXPECT_EQ(r.sampled_views().size(), 3u);
    EXPECT_EQ(r.add_views(), 1);  // view 3 resampled from its frames
    EXPECT_EQ(r.sampled_views().size(), 4u);
  }
  std::ofstream(file) << "garbage";
  Reconstruction r = c.open();  // started again from the frames
  EXPECT_TRUE(r.sampled_views().empty());
  EXPECT_EQ(r.add_views(), 4);
  const auto& n = r.refit().samples;
  EXPECT_EQ(static_cast<std::size_t>(std::accumulate(n.begin(), n.end(), 0)), samples_at_4);
  EXPECT_GT(samples_at_4, 1000u);
}

// Samples hold where the object stood: a placement measured after the scan, written into its
// spec, has every view sampled again; the same spec keeps them.
TEST(Reconstruction, ResamplesWhereTheObjectIsDescribedAnew) {
  REQUIRE_GL();
  Copy c;
  {
    Reconstruction r = c.open();
    EXPECT_EQ(r.add_views(), 4);
  }
  EXPECT_EQ(c.open().sampled_views().size(), 4u);
  std::ifstream in(c.dir / "scan.toml");
  std::string spec((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto at = spec.find("[object]\n");
  ASSERT_NE(at, std::string::npos) << spec;
  spec.insert(at + 9, "offset_mm = [3, 0, 0]\n");
  std::ofstream(c.dir / "scan.toml") << spec;
  Reconstruction r = c.open();
  EXPECT_TRUE(r.sampled_views().empty());
  EXPECT_EQ(r.add_views(), 4);
}

}  // namespace
}  // namespace gonio::daemon
