// The scan engine against the simulated gantry in process (real Modbus TCP on loopback, the
// virtual camera and lamp), in a temporary state directory.
//
// Synchronisation: the engine's observers (on_state, on_view) feed a Recorder that the test
// thread waits on with a deadline, and its gate holds the processing thread inside on_view of
// one view while the test acts (a pause, a fault), so "at view k" means exactly that. No sleep
// stands in for an event; the two waits on the simulator's state are bounded polls.

#include "gonio/daemon/scan_engine.h"
#include "../rig_files.h"

#include <fcntl.h>
#include <sys/mount.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <mutex>
#include <numbers>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <gtest/gtest.h>
#include <png.h>
#include <Eigen/Geometry>

#include "../small_disk.h"
#include "../temp_dir.h"
#include "gonio/gpu/context.h"
#include "gonio/motion/gantry.h"
#include "gonio/rig/rig_reachability.h"
#include "gonio/sim/in_process.h"
#include "gonio/sim/scene.h"
#include "gonio/sim/virtual_camera.h"

namespace gonio::daemon {
namespace {

namespace fs = std::filesystem;
namespace gd = gonio::drivers;
using Clock = std::chrono::steady_clock;

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kTimeScale = 40.0;                   // simulated seconds per wall-clock second
constexpr auto kDeadline = std::chrono::seconds(60);  // for anything the engine should do in a few

bool Contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

using gonio::test::sim_rig;

// The scans below run the virtual camera, which renders through GL: without a context they
// cannot run at all.
bool have_gl(std::string& why) {
  try {
    gpu::GlContext::create();
    return true;
  } catch (const gpu::GpuError& e) {
    why = e.what();
    return false;
  }
}
#define REQUIRE_GL()                                    \
  do {                                                  \
    std::string why_no_gl;                              \
    if (!have_gl(why_no_gl)) GTEST_SKIP() << why_no_gl; \
  } while (0)

// A fresh state directory, named for the test, removed afterwards.
struct TempDir : gonio::test::TempDir {
  TempDir()
      : gonio::test::TempDir(std::string("scan_engine_test-") +
                             ::testing::UnitTest::GetInstance()->current_test_info()->name()) {}
};

// What the engine reported, in order, and a gate that holds the processing thread inside
// on_view of one view until the test releases it.
class Recorder {
 public:
  void on_state(const ScanInfo& i) {
    std::lock_guard lock(m_);
    states_.push_back(i);
    cv_.notify_all();
  }
  void on_view(const ViewReport& r) {
    std::unique_lock lock(m_);
    views_.push_back(r);
    cv_.notify_all();
    if (r.scan == gate_scan_ && r.index == gate_index_ && !open_) {
      held_ = true;
      cv_.notify_all();
      cv_.wait(lock, [&] { return open_; });
      held_ = false;
    }
  }

  // Holds the processing thread once view `index` of `scan` is committed.
  void arm(const std::string& scan, int index) {
    std::lock_guard lock(m_);
    gate_scan_ = scan;
    gate_index_ = index;
    open_ = false;
  }
  // Waits (bounded) until the gate holds the view.
  bool wait_held() {
    std::unique_lock lock(m_);
    return cv_.wait_for(lock, kDeadline, [&] { return held_; });
  }
  void release() {
    std::lock_guard lock(m_);
    open_ = true;
    gate_scan_.clear();
    cv_.notify_all();
  }

  // Waits (bounded) until `scan` has been reported in `state` `n` times.
  bool wait_state(const std::string& scan, ScanState state, int n = 1) {
    std::unique_lock lock(m_);
    return cv_.wait_for(lock, kDeadline, [&] { return count_locked(scan, state) >= n; });
  }
  std::vector<ScanInfo> states() const {
    std::lock_guard lock(m_);
    return states_;
  }
  std::vector<int> view_indices(const std::string& scan) const {
    std::lock_guard lock(m_);
    std::vector<int> out;
    for (const auto& v : views_)
      if (v.scan == scan) out.push_back(v.index);
    return out;
  }

 private:
  int count_locked(const std::string& scan, ScanState state) const {
    int n = 0;
    for (const auto& s : states_) n += s.id == scan && s.state == state;
    return n;
  }
  mutable std::mutex m_;
  std::condition_variable cv_;
  std::vector<ScanInfo> states_;
  std::vector<ViewReport> views_;
  std::string gate_scan_;
  int gate_index_ = -1;
  bool open_ = true, held_ = false;
};

// The simulated rig in process, and an engine on it in a fresh state directory.
struct Harness {
  TempDir dir;
  Recorder rec;
  gonio::sim::InProcessSim sim;
  std::unique_ptr<ScanEngine> engine;

  // state: the state directory; empty: dir.
  explicit Harness(double time_scale = kTimeScale, fs::path state = {})
      : sim(GONIO_SOURCE_DIR "/config/sim.toml", time_scale), state_dir(state.empty() ? dir.path : state) {
    restart();
  }
  // A new engine on the same state directory, as goniod started again; `meanwhile` runs while
  // none is there.
  void restart(const std::function<void()>& meanwhile = {}) {
    engine.reset();
    if (meanwhile) meanwhile();
    EngineOptions o;
    o.state_dir = state_dir;
    o.on_state = [this](const ScanInfo& i) { rec.on_state(i); };
    o.on_view = [this](const ViewReport& r) { rec.on_view(r); };
    engine = std::make_unique<ScanEngine>(std::make_unique<rig::Rig>(sim.rig(), sim.devices()), std::move(o));
  }
  fs::path state_dir;
  // The gate is opened before the engine stops, whatever a failed assertion left behind.
  ~Harness() {
    rec.release();
    engine.reset();
  }
  // View moves the gantry was commanded (each writes the four axes' targets; homing writes none).
  int moves() { return static_cast<int>(sim.server().received_targets().size()) / 4; }
};

// Polls `done` until it holds or the deadline passes; returns whether it holds. A look every
// millisecond: a tight loop on the simulator's state would hold its lock from the server thread,
// whose answers then time out.
template <class Predicate>
bool poll_until(Predicate done) {
  const auto give_up = Clock::now() + kDeadline;
  while (!done()) {
    if (Clock::now() > give_up) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

// A small planned scan of the sim's own scene object.
std::string planned_spec(int views, int seed = 1) {
  std::ostringstream s;
  s << "name = \"planned\"\n"
       "[object]\n"
       "mesh = \"torus\"\n"
       "radius_mm = 120\n"
       "[planner]\n"
       "strategy = \"planner\"\n"
       "seed = "
    << seed
    << "\n"
       "atlas = 48\n"
       "sphere_points = 16\n"
       "refine_evaluations = 12\n"
       "[budget]\n"
       "views = "
    << views << "\n";
  return s.str();
}

struct Dir {
  Eigen::Vector3d camera, light;
};

// Six given views, each far from the last on every axis: a fault injected at any view meets a
// move of every axis. Every axis keeps between 20 and 120 degrees, within a factor of two of
// each other view's: gonio-sim ends a move when `from + (target - from) == target` exactly, which
// can fail by one rounding for a move from a fractional count (where a fault or an e-stop
// stopped the axis) across a wider range, and then the move never ends (Axis::step in
// sim/src/sim_server.cpp).
const std::vector<Dir>& listed_views() {
  static const std::vector<Dir> views = [] {
    const double joints_deg[][4] = {{60, 20, 60, 40},   {115, 40, 115, 21}, {64, 22, 62, 38},
                                    {118, 38, 110, 23}, {62, 24, 64, 36},   {112, 36, 116, 25}};
    const gd::GantryKinematics kin(sim_rig());
    std::vector<Dir> out;
    for (const auto& d : joints_deg) {
      const gd::RigPose p = kin.forward({d[0] * kDeg, d[1] * kDeg, d[2] * kDeg, d[3] * kDeg});
      out.push_back({p.camera_in_object.normalized(), p.light_in_object.normalized()});
    }
    return out;
  }();
  return views;
}

std::string vec(const Eigen::Vector3d& v) {
  std::ostringstream s;
  s.precision(17);
  s << "[" << v.x() << ", " << v.y() << ", " << v.z() << "]";
  return s.str();
}

std::string listed_spec(const std::vector<Dir>& views) {
  std::ostringstream s;
  s << "name = \"listed\"\n"
       "[object]\n"
       "mesh = \"torus\"\n"
       "radius_mm = 120\n"
       "[planner]\n"
       "strategy = \"views\"\n"
       "atlas = 32\n";
  for (const auto& v : views) s << "[[view]]\ncamera = " << vec(v.camera) << "\nlight = " << vec(v.light) << "\n";
  return s.str();
}

// Every committed view of the scan, by index: exactly 0 ... n-1, each once.
void ExpectIndices(const std::vector<ViewRow>& rows, int n) {
  ASSERT_EQ(static_cast<int>(rows.size()), n);
  for (int k = 0; k < n; ++k) {
    EXPECT_EQ(rows[k].index, k);
    EXPECT_EQ(rows[k].record.at("index").get<int>(), k);
  }
}

// The view folders of a scan (no temporaries, no debris).
std::vector<std::string> view_folders(Journal& j, const std::string& id) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(j.scan_dir(id) / "views")) out.push_back(e.path().filename().string());
  std::sort(out.begin(), out.end());
  return out;
}

struct Exr {
  int width = 0, height = 0;
  std::vector<float> y, valid;
};

Exr read_exr(const fs::path& path) {
  Imf::InputFile in(path.c_str());
  const auto dw = in.header().dataWindow();
  Exr e;
  e.width = dw.max.x - dw.min.x + 1;
  e.height = dw.max.y - dw.min.y + 1;
  if (dw.min.x != 0 || dw.min.y != 0) throw std::runtime_error("unexpected data window");
  e.y.resize(static_cast<std::size_t>(e.width) * e.height);
  e.valid.resize(e.y.size());
  Imf::FrameBuffer fb;
  fb.insert("Y", Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(e.y.data()), sizeof(float), sizeof(float) * e.width));
  fb.insert("valid",
            Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(e.valid.data()), sizeof(float), sizeof(float) * e.width));
  in.setFrameBuffer(fb);
  in.readPixels(dw.min.y, dw.max.y);
  return e;
}

struct Png {
  int width = 0, height = 0;
  std::vector<std::uint16_t> values;
};

// A 16-bit grey PNG as the engine writes a frame; throws where it is not one.
Png read_png16(const fs::path& path) {
  std::unique_ptr<FILE, int (*)(FILE*)> file(std::fopen(path.c_str(), "rb"), &std::fclose);
  if (!file) throw std::runtime_error("cannot read " + path.string());
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  const auto out = std::make_unique<Png>();  // not a local that changes after setjmp
  if (!info || setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, nullptr);
    throw std::runtime_error("cannot decode " + path.string());
  }
  png_init_io(png, file.get());
  png_read_info(png, info);
  if (png_get_bit_depth(png, info) != 16 || png_get_color_type(png, info) != PNG_COLOR_TYPE_GRAY) {
    png_destroy_read_struct(&png, &info, nullptr);
    throw std::runtime_error(path.string() + " is not 16-bit grey");
  }
  png_set_swap(png);  // PNG stores 16-bit samples big-endian
  out->width = static_cast<int>(png_get_image_width(png, info));
  out->height = static_cast<int>(png_get_image_height(png, info));
  out->values.resize(static_cast<std::size_t>(out->width) * out->height);
  for (int y = 0; y < out->height; ++y)
    png_read_row(png, reinterpret_cast<png_bytep>(out->values.data() + static_cast<std::size_t>(y) * out->width),
                 nullptr);
  png_destroy_read_struct(&png, &info, nullptr);
  return std::move(*out);
}

// Pearson correlation of a and b over the pixels where `mask` is set.
double correlation(const std::vector<float>& a, const std::vector<float>& b, const std::vector<bool>& mask) {
  double n = 0, sa = 0, sb = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (mask[i]) {
      n += 1;
      sa += a[i];
      sb += b[i];
    }
  const double ma = sa / n, mb = sb / n;
  double cab = 0, caa = 0, cbb = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (mask[i]) {
      cab += (a[i] - ma) * (b[i] - mb);
      caa += (a[i] - ma) * (a[i] - ma);
      cbb += (b[i] - mb) * (b[i] - mb);
    }
  return cab / std::sqrt(caa * cbb);
}

// --- 1 -------------------------------------------------------------------------------------

// A 12-view planned scan runs to the end: every view journalled with its files, its record
// plausible, and its radiance the scene as seen from the joints the record gives.
TEST(ScanEngine, EndToEnd) {
  REQUIRE_GL();
  Harness h;
  ScanEngine& e = *h.engine;
  const std::string id = e.create(planned_spec(12), "end_to_end.toml");
  EXPECT_EQ(e.info(id).state, ScanState::created);
  const Validation v = e.validate(id);
  ASSERT_TRUE(v.ok()) << v.problems.front();
  EXPECT_EQ(e.info(id).state, ScanState::validated);
  e.start(id);
  ASSERT_TRUE(h.rec.wait_state(id, ScanState::completed));
  e.wait_idle();

  const ScanInfo info = e.info(id);
  EXPECT_EQ(info.state, ScanState::completed);
  EXPECT_EQ(info.message, "");
  EXPECT_EQ(info.views_done, 12);
  EXPECT_EQ(info.views_total, 12);
  EXPECT_EQ(h.moves(), 12);
  const std::vector<ViewRow> rows = e.views(id);
  ExpectIndices(rows, 12);
  EXPECT_EQ(h.rec.view_indices(id), (std::vector<int>{0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11}));

  const gd::RigConfig rig = h.sim.rig();
  const gd::AxisRole roles[] = {gd::AxisRole::turntable, gd::AxisRole::camera_elevation, gd::AxisRole::light_azimuth,
                                gd::AxisRole::light_elevation};
  std::vector<std::string> names;
  for (int k = 0; k < 12; ++k) {
    const fs::path dir = e.journal().view_dir(id, k);
    names.push_back(dir.filename().string());
    for (std::string f : {"radiance.exr", "view.json"}) EXPECT_TRUE(fs::is_regular_file(dir / f)) << dir / f;
    for (int b = 0; b < 5; ++b) {
      EXPECT_TRUE(fs::is_regular_file(dir / ("lit_" + std::to_string(b) + ".png"))) << dir;
      EXPECT_TRUE(fs::is_regular_file(dir / ("dark_" + std::to_string(b) + ".png"))) << dir;
    }
    // view.json is the journal's row.
    std::ifstream meta(dir / "view.json");
    EXPECT_EQ(nlohmann::json::parse(meta), rows[k].record) << k;

    const nlohmann::json& r = rows[k].record;
    EXPECT_GT(r.at("gain").get<double>(), 0.0) << k;
    EXPECT_EQ(r.at("exposures_s").size(), 5u);
    EXPECT_TRUE(r.at("dark_frames").get<bool>());
    EXPECT_EQ(r.at("width").get<int>(), rig.camera.width);
    EXPECT_EQ(r.at("height").get<int>(), rig.camera.height);
    EXPECT_GT(r.at("valid_fraction").get<double>(), 0.1) << k;
    const gd::Joints planned = rig::joints_from_json(r.at("joints_deg")),
                     reached = rig::joints_from_json(r.at("reached_joints_deg"));
    for (gd::AxisRole role : roles) {
      const gd::AxisConfig& a = rig.axis(role);
      EXPECT_GE(reached[role], a.soft_min) << k << " " << a.name;
      EXPECT_LE(reached[role], a.soft_max) << k << " " << a.name;
      EXPECT_NEAR(reached[role], planned[role], a.tolerance + 1e-9) << k << " " << a.name;
    }
    // The camera where the kinematics put it for the reached joints, along the planned direction.
    const gd::GantryKinematics kin(rig);
    const gd::RigPose pose = kin.forward(reached);
    const Eigen::Vector3d cam(r.at("camera_in_object_m")[0], r.at("camera_in_object_m")[1],
                              r.at("camera_in_object_m")[2]);
    EXPECT_LT((pose.camera_in_object - cam).norm(), 1e-9) << k;
    const Eigen::Vector3d dir_planned(r.at("camera")[0], r.at("camera")[1], r.at("camera")[2]);
    EXPECT_LT(std::acos(std::clamp(dir_planned.normalized().dot(cam.normalized()), -1.0, 1.0)), 0.1 * kDeg) << k;
  }
  EXPECT_EQ(view_folders(e.journal(), id), names);  // nothing else: no temporaries

  // The frames show the object lit from where the journal says: the measured radiance against
  // the scene rendered at the record's reached joints, over the pixels the HDR found valid.
  gonio::sim::Scene scene(h.sim.sim());
  const gd::GantryKinematics kin(rig);
  auto render = [&](int k) {
    return scene.radiance(kin.forward(rig::joints_from_json(rows[k].record.at("reached_joints_deg"))), 1.0,
                          rig.camera.width, rig.camera.height);
  };
  // Each view against itself, and against the view whose joints lie farthest from its own. The
  // object's pixels are those the HDR merge found valid (the background is under-exposed in
  // every frame). Measured: the middle frame of the bracket less its dark frame (20 ms: nothing
  // on the object comes near the 12-bit converter's top there), and the merged radiance where
  // no frame of the bracket clipped.
  const gonio::sim::SensorModel sensor;
  const double clip = 0.95 * (std::pow(2.0, sensor.bits) - 1);
  const double counts_per_radiance_second =
      sensor.electrons_per_radiance_second * (std::pow(2.0, sensor.bits) - 1) / sensor.full_well;
  for (int k : {2, 7}) {
    const fs::path dir = e.journal().view_dir(id, k);
    const Exr measured = read_exr(dir / "radiance.exr");
    const Png lit = read_png16(dir / "lit_2.png"), dark = read_png16(dir / "dark_2.png"),
              longest = read_png16(dir / "lit_4.png");
    ASSERT_EQ(measured.width, rig.camera.width);
    ASSERT_EQ(measured.height, rig.camera.height);
    ASSERT_EQ(lit.values.size(), measured.y.size());
    std::vector<bool> object(measured.y.size()), unclipped(measured.y.size());
    std::vector<float> frame(measured.y.size());
    int n_object = 0, n_unclipped = 0, n_clipped_valid = 0;
    for (std::size_t i = 0; i < object.size(); ++i) {
      object[i] = measured.valid[i] == 1.0f;
      unclipped[i] = object[i] && longest.values[i] < clip;
      n_object += object[i];
      n_unclipped += unclipped[i];
      n_clipped_valid += object[i] && !unclipped[i];
      frame[i] = static_cast<float>(double(lit.values[i]) - double(dark.values[i]));
    }
    ASSERT_GT(n_object, 5000) << k;
    ASSERT_GT(n_unclipped, 5000) << k;
    const gd::Joints mine = rig::joints_from_json(rows[k].record.at("reached_joints_deg"));
    int other = -1;
    double farthest = 0;
    for (int m = 0; m < 12; ++m) {
      const gd::Joints j = rig::joints_from_json(rows[m].record.at("reached_joints_deg"));
      const double d = std::abs(j.turntable - mine.turntable) + std::abs(j.camera_elevation - mine.camera_elevation) +
                       std::abs(j.light_azimuth - mine.light_azimuth) +
                       std::abs(j.light_elevation - mine.light_elevation);
      if (d > farthest) farthest = d, other = m;
    }
    const std::vector<float> own = render(k), wrong = render(other);
    const double frame_right = correlation(own, frame, object), frame_wrong = correlation(wrong, frame, object);
    const double hdr_right = correlation(own, measured.y, unclipped),
                 hdr_wrong = correlation(wrong, measured.y, unclipped);
    const double hdr_all = correlation(own, measured.y, object);
    // The HDR's units: counts per second of the 12-bit converter.
    std::vector<double> ratio;
    for (std::size_t i = 0; i < own.size(); ++i)
      if (unclipped[i] && own[i] > 0.05f) ratio.push_back(measured.y[i] / own[i]);
    std::nth_element(ratio.begin(), ratio.begin() + ratio.size() / 2, ratio.end());
    const double median_ratio = ratio[ratio.size() / 2];
    std::cout << "[ figures  ] view " << k << ": " << n_object << " object pixels (" << n_clipped_valid
              << " clipped in the longest exposure); lit_2 - dark_2 vs render: r = " << frame_right << " own joints, "
              << frame_wrong << " view " << other << "'s; radiance.exr (unclipped): r = " << hdr_right << " own, "
              << hdr_wrong << " view " << other << "'s; radiance.exr over all valid pixels: r = " << hdr_all
              << "; median radiance.exr / render = " << median_ratio << " (sensor: " << counts_per_radiance_second
              << ")\n";
    RecordProperty("frame_correlation_view_" + std::to_string(k), std::to_string(frame_right));
    RecordProperty("hdr_correlation_view_" + std::to_string(k), std::to_string(hdr_right));
    EXPECT_GT(frame_right, 0.95) << k;
    EXPECT_LT(frame_wrong, frame_right - 0.3) << k << " vs " << other;
    EXPECT_GT(hdr_right, 0.95) << k;
    EXPECT_LT(hdr_wrong, hdr_right - 0.3) << k << " vs " << other;
    EXPECT_NEAR(median_ratio / counts_per_radiance_second, 1.0, 0.05) << k;
  }
}

// --- 2 -------------------------------------------------------------------------------------

// The rule of a pause: the acquisition thread looks for a pause (or an abort) each time it takes
// the next planned view, before it moves; every view the gantry has been sent to is then
// photographed and committed, and none after. A scan is a pipeline: while the processing
// thread writes view k, one captured view waits for it (the queue holds one) and a second waits
// to be queued, so a pause asked once view k is committed ends with k + 1 ... k + 3 views,
// always as many as the gantry's view moves.
TEST(ScanEngine, PauseResumeAbort) {
  REQUIRE_GL();
  Harness h;
  ScanEngine& e = *h.engine;
  constexpr int kViews = 8, kPauseAt = 2;
  const std::string a = e.create(planned_spec(kViews), "pause.toml");
  h.rec.arm(a, kPauseAt);
  e.start(a);
  ASSERT_TRUE(h.rec.wait_held());
  EXPECT_EQ(e.info(a).state, ScanState::running);
  EXPECT_THROW(e.remove(a), ScanError);  // refused while running
  // With view k held in on_view the pipeline fills: view k+1 queued for the processing thread,
  // k+2 moved to and photographed. Then nothing more moves (bounded wait).
  ASSERT_TRUE(poll_until([&] { return h.moves() >= kPauseAt + 3; }));
  ASSERT_EQ(h.moves(), kPauseAt + 3);
  e.pause(a);
  h.rec.release();
  ASSERT_TRUE(h.rec.wait_state(a, ScanState::paused));
  e.wait_idle();
  ScanInfo i = e.info(a);
  EXPECT_EQ(i.state, ScanState::paused);
  EXPECT_EQ(i.message, "paused");
  EXPECT_EQ(i.views_done, kPauseAt + 3) << "the views in the pipeline are committed, and no more";
  EXPECT_EQ(i.views_done, h.moves()) << "a view the gantry was sent to was not committed, or one was committed unmoved";
  const int paused_after = i.views_done;
  RecordProperty("paused_after_views", paused_after);
  std::cout << "[ figures  ] pause asked at view index " << kPauseAt << ": paused with " << paused_after
            << " views committed, " << h.moves() << " view moves made\n";
  ExpectIndices(e.views(a), paused_after);
  EXPECT_EQ(static_cast<int>(view_folders(e.journal(), a).size()), paused_after);  // no temporaries left
  EXPECT_THROW(e.pause(a), ScanError);  // only a running or queued scan pauses
  EXPECT_THROW(e.start(a), ScanError);  // a paused scan resumes, it does not start

  e.resume(a);
  ASSERT_TRUE(h.rec.wait_state(a, ScanState::completed));
  e.wait_idle();
  i = e.info(a);
  EXPECT_EQ(i.views_done, kViews);
  EXPECT_EQ(i.views_total, kViews);
  ExpectIndices(e.views(a), kViews);
  EXPECT_EQ(h.moves(), kViews) << "the resumed run moved to a view again";
  std::vector<int> reported = h.rec.view_indices(a);
  EXPECT_EQ(reported, (std::vector<int>{0, 1, 2, 3, 4, 5, 6, 7})) << "each view committed once, in order";
  EXPECT_EQ(static_cast<int>(view_folders(e.journal(), a).size()), kViews);
  EXPECT_THROW(e.resume(a), ScanError);  // completed

  // Abort mid-scan: the committed views stay; a running scan cannot be removed, an aborted one can.
  const std::string b = e.create(planned_spec(kViews, 3), "abort.toml");
  constexpr int kAbortAt = 1;
  h.rec.arm(b, kAbortAt);
  const int moves_before = h.moves();
  e.start(b);
  ASSERT_TRUE(h.rec.wait_held());
  try {
    e.remove(b);
    ADD_FAILURE() << "removed a running scan";
  } catch (const ScanError& x) {
    EXPECT_TRUE(Contains(x.what(), "running")) << x.what();
  }
  e.abort(b);
  h.rec.release();
  ASSERT_TRUE(h.rec.wait_state(b, ScanState::aborted));
  e.wait_idle();
  i = e.info(b);
  EXPECT_EQ(i.state, ScanState::aborted);
  // Asked at once, wherever the pipeline stood: between k + 1 and k + 3, as many as were moved to.
  EXPECT_GE(i.views_done, kAbortAt + 1);
  EXPECT_LE(i.views_done, kAbortAt + 3);
  EXPECT_EQ(i.views_done, h.moves() - moves_before);
  EXPECT_EQ(i.message, "aborted after " + std::to_string(i.views_done) + " views");
  std::cout << "[ figures  ] abort asked at view index " << kAbortAt << ": aborted with " << i.views_done << " views\n";
  ExpectIndices(e.views(b), i.views_done);
  for (int k = 0; k < i.views_done; ++k) EXPECT_TRUE(fs::is_regular_file(e.journal().view_dir(b, k) / "radiance.exr"));
  EXPECT_THROW(e.resume(b), ScanError);
  EXPECT_THROW(e.abort(b), ScanError);  // aborted already
  e.remove(b);
  EXPECT_FALSE(fs::exists(e.journal().scan_dir(b)));
  EXPECT_THROW(e.info(b), ScanError);
  EXPECT_EQ(e.info(a).views_done, kViews);  // the other scan untouched
  // The deleted scan, the newest, leaves its id behind: the next scan gets one of its own.
  const std::string c = e.create(planned_spec(2), "c.toml");
  EXPECT_NE(c, b);
  EXPECT_NE(c, a);
}

// --- 3 -------------------------------------------------------------------------------------

// Two scans started back to back: one runs, the other waits queued until the first completes.
TEST(ScanEngine, Queue) {
  REQUIRE_GL();
  Harness h;
  ScanEngine& e = *h.engine;
  const std::string a = e.create(planned_spec(4, 1), "a.toml"), b = e.create(planned_spec(4, 2), "b.toml");
  h.rec.arm(a, 0);
  e.start(a);
  e.start(b);
  ASSERT_TRUE(h.rec.wait_held());
  // While the first runs (held at its first view) the second is queued, and stays so.
  EXPECT_EQ(e.info(a).state, ScanState::running);
  EXPECT_EQ(e.info(b).state, ScanState::queued);
  EXPECT_EQ(e.info(b).views_done, 0);
  EXPECT_THROW(e.remove(b), ScanError);  // refused while queued
  EXPECT_THROW(e.home(), ScanError);     // manual control refused while a scan runs
  h.rec.release();
  ASSERT_TRUE(h.rec.wait_state(b, ScanState::completed));
  e.wait_idle();
  EXPECT_EQ(e.info(a).state, ScanState::completed);
  EXPECT_EQ(e.info(a).views_done, 4);
  EXPECT_EQ(e.info(b).views_done, 4);
  EXPECT_EQ(h.moves(), 8);

  // on_state, in order: never two scans running; b runs only after a completed.
  std::vector<std::string> seq;
  std::set<std::string> running;
  std::size_t max_running = 0;
  for (const auto& s : h.rec.states()) {
    seq.push_back((s.id == a ? "a:" : "b:") + std::string(to_string(s.state)));
    if (s.state == ScanState::running) {
      running.insert(s.id);
    } else {
      running.erase(s.id);
    }
    max_running = std::max(max_running, running.size());
  }
  EXPECT_EQ(max_running, 1u);
  const std::vector<std::string> expected = {"a:validated", "a:queued",    "b:validated", "b:queued",
                                             "a:running",   "a:completed", "b:running",   "b:completed"};
  auto pos = [&](const std::string& x) { return std::find(seq.begin(), seq.end(), x) - seq.begin(); };
  std::ostringstream all;
  for (const auto& x : seq) all << x << " ";
  for (const auto& x : expected) EXPECT_EQ(std::count(seq.begin(), seq.end(), x), 1) << x << " in " << all.str();
  EXPECT_LT(pos("a:queued"), pos("a:running")) << all.str();
  EXPECT_LT(pos("b:queued"), pos("a:completed")) << all.str();
  EXPECT_LT(pos("a:completed"), pos("b:running")) << all.str();
  EXPECT_EQ(seq.back(), "b:completed") << all.str();
  std::cout << "[ figures  ] on_state: " << all.str() << "\n";
}

// --- 4 -------------------------------------------------------------------------------------

// A scan paused after three views and resumed plans the very views an uninterrupted scan of the
// same spec plans, in another state directory on another simulator.
TEST(ScanEngine, ResumedScanPlansTheSameViews) {
  REQUIRE_GL();
  constexpr int kViews = 8;
  const std::string spec = planned_spec(kViews, 11);
  std::vector<ViewRow> straight, resumed;
  {
    Harness h;
    const std::string id = h.engine->create(spec, "straight.toml");
    h.engine->start(id);
    ASSERT_TRUE(h.rec.wait_state(id, ScanState::completed));
    straight = h.engine->views(id);
  }
  int paused_after = 0;
  {
    Harness h;
    const std::string id = h.engine->create(spec, "resumed.toml");
    h.rec.arm(id, 2);
    h.engine->start(id);
    ASSERT_TRUE(h.rec.wait_held());
    h.engine->pause(id);
    h.rec.release();
    ASSERT_TRUE(h.rec.wait_state(id, ScanState::paused));
    paused_after = h.engine->info(id).views_done;
    h.engine->resume(id);
    ASSERT_TRUE(h.rec.wait_state(id, ScanState::completed));
    resumed = h.engine->views(id);
  }
  EXPECT_GE(paused_after, 3);  // at once after view 2: 3 ... 6 views (see PauseResumeAbort)
  EXPECT_LE(paused_after, 6);
  EXPECT_LT(paused_after, kViews);
  ASSERT_EQ(straight.size(), static_cast<std::size_t>(kViews));
  ASSERT_EQ(resumed.size(), static_cast<std::size_t>(kViews));
  double worst = 0;
  for (int k = 0; k < kViews; ++k) {
    for (const char* key : {"camera", "light", "joints_deg"}) {
      const auto& x = straight[k].record.at(key);
      const auto& y = resumed[k].record.at(key);
      ASSERT_EQ(x.size(), y.size());
      for (std::size_t c = 0; c < x.size(); ++c) {
        worst = std::max(worst, std::abs(x[c].get<double>() - y[c].get<double>()));
        EXPECT_NEAR(x[c].get<double>(), y[c].get<double>(), 1e-9) << "view " << k << " " << key << "[" << c << "]";
      }
    }
    EXPECT_NEAR(straight[k].record.at("gain").get<double>(), resumed[k].record.at("gain").get<double>(),
                1e-9 * std::abs(straight[k].record.at("gain").get<double>()))
        << k;
  }
  std::cout << "[ figures  ] paused after " << paused_after << " views; largest difference from the uninterrupted scan "
            << worst << "\n";
}

// --- 5 -------------------------------------------------------------------------------------

// What validation refuses, naming the view, the file, the line and the key; and what it predicts.
TEST(ScanEngine, Validation) {
  Harness h;
  ScanEngine& e = *h.engine;
  // A given view the rig cannot take, by its number.
  {
    std::vector<Dir> views = {listed_views()[0], {{0, 0, -1}, {1, 0, 0.5}}, listed_views()[2]};  // camera straight down
    const std::string id = e.create(listed_spec(views), "down.toml");
    const Validation v = e.validate(id);
    ASSERT_EQ(v.problems.size(), 1u);
    EXPECT_TRUE(v.problems[0].starts_with("view 2: ")) << v.problems[0];
    EXPECT_TRUE(Contains(v.problems[0], "camera_arm")) << v.problems[0];
    EXPECT_TRUE(Contains(v.problems[0], "soft limits")) << v.problems[0];
    EXPECT_EQ(e.info(id).state, ScanState::created);
    try {
      e.start(id);
      ADD_FAILURE() << "started a scan with an unreachable view";
    } catch (const ScanError& x) {
      EXPECT_TRUE(Contains(x.what(), "not valid")) << x.what();
      EXPECT_TRUE(Contains(x.what(), "view 2: ")) << x.what();
    }
    EXPECT_EQ(e.info(id).state, ScanState::created);
    EXPECT_EQ(e.info(id).message, v.problems[0]);
  }
  {
    // Light and camera 2 degrees apart (the rig's arms keep 8 apart).
    const Eigen::Vector3d camera(1, 0, 0.5);
    const Eigen::Vector3d light = Eigen::AngleAxisd(2 * kDeg, Eigen::Vector3d::UnitZ()) * camera;
    const std::string id = e.create(listed_spec({listed_views()[0], listed_views()[1], {camera, light}}), "close.toml");
    const Validation v = e.validate(id);
    ASSERT_EQ(v.problems.size(), 1u);
    EXPECT_TRUE(v.problems[0].starts_with("view 3: ")) << v.problems[0];
    EXPECT_TRUE(Contains(v.problems[0], "apart, less than the minimum 8 deg")) << v.problems[0];
  }
  // A valid listed scan: motion is the sum of the trapezoid moves from the home pose, view to
  // view; exposures the brackets and their darks.
  const std::string id = e.create(listed_spec(listed_views()), "listed.toml");
  const Validation v = e.validate(id);
  ASSERT_TRUE(v.ok()) << v.problems.front();
  const gd::RigConfig rig = h.sim.rig();
  const rig::RigReachability reach(rig);
  const gd::Gantry gantry(rig);  // for move_time; not connected
  gd::Joints at;
  for (const auto& a : rig.axes) at[a.role] = a.home_position;
  const double distance = rig.camera_radius / 0.120;
  double motion = 0;
  for (const auto& d : listed_views()) {
    const auto j = reach.joints({distance * d.camera.normalized(), distance * d.light.normalized()}, at);
    ASSERT_TRUE(j.has_value());
    motion += gantry.move_time(at, *j);
    at = *j;
  }
  double bracket = 0;
  for (int k = 0; k < 5; ++k) bracket += rig.camera.exposure * std::pow(4.0, k - 2);
  EXPECT_NEAR(v.motion_seconds, motion, 1e-9 * motion);
  EXPECT_NEAR(v.exposure_seconds, 6 * 2 * bracket, 1e-12);
  EXPECT_NEAR(v.predicted_seconds, v.motion_seconds + v.exposure_seconds, 1e-12);
  EXPECT_GT(v.motion_seconds, 6 * 0.5);  // every move turns every axis a long way
  EXPECT_EQ(e.info(id).state, ScanState::validated);

  // And the moves take about that long on the simulated gantry (the simulator's clock).
  std::string why;
  if (have_gl(why)) {
    e.start(id);
    ASSERT_TRUE(h.rec.wait_state(id, ScanState::completed));
    double moved = 0;
    for (const auto& r : e.views(id)) moved += r.record.at("move_s").get<double>() * kTimeScale;
    std::cout << "[ figures  ] predicted " << v.predicted_seconds << " s (motion " << v.motion_seconds
              << " s, exposures " << v.exposure_seconds << " s); the moves took " << moved << " simulated seconds\n";
    RecordProperty("predicted_motion_s", std::to_string(v.motion_seconds));
    RecordProperty("measured_motion_s", std::to_string(moved));
    EXPECT_GT(moved, 0.98 * v.motion_seconds);  // no move beats its trapezoid
    EXPECT_LT(moved, 1.5 * v.motion_seconds + 6 * 0.5);
  }

  // Specs refused when created: the file, the line and the key.
  struct Bad {
    std::string text, message;
  };
  const std::string object = "[object]\nmesh = \"torus\"\nradius_mm = 120\n";
  const std::vector<Bad> bad = {
      {object + "[planner]\nstrategy = \"planner\"\nfrobnicate = 1\n", "bad.toml:6: planner.frobnicate: unknown key"},
      {object + "[budget]\nviews = -1\n", "bad.toml:5: budget.views: -1 is out of range [1, 10000]"},
      {object + "[planner]\nnorm = \"3\"\n", "bad.toml:5: planner.norm: "},
      {"[object]\nmesh = \"part.obj\"\nunits = \"furlong\"\n",
       "bad.toml:3: object.units: must be mm, cm, m or in, not 'furlong'"},
      {"name = \"no mesh\"\n[object]\nunits = \"mm\"\n", "bad.toml:2: object.mesh: missing"},
      {object + "[capture]\nhdr_frames = 0\n", "bad.toml:5: capture.hdr_frames: 0 is out of range [1, 15]"},
      {object + "[[view]]\ncamera = [1, 0, 0]\nlight = [0, 1, 0]\n",
       "bad.toml:4: view: given views need strategy = \"views\""},
      {object + "[planner\n", "bad.toml:4: "},
  };
  for (const auto& b : bad) {
    try {
      e.create(b.text, "bad.toml");
      ADD_FAILURE() << "accepted:\n" << b.text;
    } catch (const base::ConfigError& x) {
      EXPECT_TRUE(std::string(x.what()).starts_with(b.message)) << x.what() << "\nwanted: " << b.message;
    }
  }
  // A mesh file that does not exist parses (a path), and validation names it.
  const fs::path missing = h.dir.path / "no-such-part.obj";
  const std::string m = e.create("[object]\nmesh = \"no-such-part.obj\"\n", "part.toml", h.dir.path);
  const Validation mv = e.validate(m);
  ASSERT_FALSE(mv.ok());
  EXPECT_TRUE(Contains(mv.problems[0], missing.string())) << mv.problems[0];
  EXPECT_THROW(e.start(m), ScanError);
  EXPECT_EQ(e.info(m).state, ScanState::created);
}

// --- 6 -------------------------------------------------------------------------------------

// A fault injected at a view of a six-view scan of given views: the scan pauses naming it; once
// the simulator has the fault cleared, engine.clear() and resume() run it to its end, every
// view exactly once.
struct FaultCase {
  std::function<void(Harness&)> inject;         // with the processing thread held at view 1
  std::function<void(Harness&)> after_release;  // once it goes on (default: nothing)
  std::vector<std::string> message;             // the pause's message holds one of these
  std::function<void(Harness&)> clear;          // in the simulator
};

void RunFaultCase(const FaultCase& c, double time_scale = kTimeScale) {
  Harness h(time_scale);
  ScanEngine& e = *h.engine;
  const std::string id = e.create(listed_spec(listed_views()), "fault.toml");
  h.rec.arm(id, 1);
  e.start(id);
  ASSERT_TRUE(h.rec.wait_held());
  c.inject(h);
  h.rec.release();
  if (c.after_release) c.after_release(h);
  ASSERT_TRUE(h.rec.wait_state(id, ScanState::paused));
  e.wait_idle();
  const ScanInfo paused = e.info(id);
  EXPECT_EQ(paused.state, ScanState::paused);
  EXPECT_TRUE(paused.message.starts_with("fault: ")) << paused.message;
  bool named = false;
  for (const auto& m : c.message) named = named || Contains(paused.message, m);
  EXPECT_TRUE(named) << paused.message;
  EXPECT_GE(paused.views_done, 2);
  EXPECT_LT(paused.views_done, 6);
  ExpectIndices(e.views(id), paused.views_done);
  std::cout << "[ figures  ] paused with " << paused.views_done << " views: " << paused.message << "\n";
  ::testing::Test::RecordProperty("message", paused.message);

  c.clear(h);
  e.clear();
  e.resume(id);
  ASSERT_TRUE(h.rec.wait_state(id, ScanState::completed));
  e.wait_idle();
  const ScanInfo done = e.info(id);
  EXPECT_EQ(done.views_done, 6);
  EXPECT_EQ(done.message, "");
  ExpectIndices(e.views(id), 6);
  EXPECT_EQ(h.rec.view_indices(id), (std::vector<int>{0, 1, 2, 3, 4, 5}));
  EXPECT_EQ(static_cast<int>(view_folders(e.journal(), id).size()), 6);
}

TEST(ScanEngineFaults, DriveFault) {
  REQUIRE_GL();
  RunFaultCase({[](Harness& h) { h.sim.server().drive_fault("light_arm", 7); },
                {},
                {"fault: motion: axis 'light_arm': drive fault 2"},
                [](Harness& h) { h.sim.server().drive_fault("light_arm", 0); }});
}

TEST(ScanEngineFaults, Stall) {
  REQUIRE_GL();
  RunFaultCase({[](Harness& h) { h.sim.server().stall("turntable", true); },
                {},
                {"fault: motion: axis 'turntable': drive fault 1"},
                [](Harness& h) { h.sim.server().stall("turntable", false); }});
}

// The drive's fault cleared in the simulator (drive_fault 0) is a healthy drive again, its switches
// released, as after a real axis has been backed off its switch.
TEST(ScanEngineFaults, LimitSwitch) {
  REQUIRE_GL();
  RunFaultCase({[](Harness& h) { h.sim.server().hit_limit("camera_arm", true); },
                {},
                {"fault: motion: axis 'camera_arm': drive fault 3 (limit switch)"},
                [](Harness& h) { h.sim.server().drive_fault("camera_arm", 0); }});
}

// A server that hears but does not answer: the request times out. The message is that of the
// device whose request met the hang: a moving axis ("fault: motion: ... link lost during
// motion"), the link ("fault: no answer from the rig: ...") or the lamp on the same bus
// ("fault: light: ..."); each ends "Connection timed out".
TEST(ScanEngineFaults, HungServer) {
  REQUIRE_GL();
  RunFaultCase({[](Harness& h) { h.sim.server().hang_for(30.0); },
                {},
                {"timed out"},
                [](Harness& h) { h.sim.server().hang_for(0.0); }});
}

// An e-stop from the test's thread while the gantry moves to the next view (the moves are long
// at this time scale: each turns the turntable some 50 degrees, 0.3 s of wall-clock time).
TEST(ScanEngineFaults, EstopMidMove) {
  REQUIRE_GL();
  int targets_at_hold = 0;
  RunFaultCase({[&](Harness& h) { targets_at_hold = static_cast<int>(h.sim.server().received_targets().size()); },
                [&](Harness& h) {
                  // Once the next move's four targets are on the wire, it is under way.
                  ASSERT_TRUE(poll_until([&] {
                    return static_cast<int>(h.sim.server().received_targets().size()) >= targets_at_hold + 4;
                  }));
                  h.engine->estop();
                },
                {"fault: motion: e-stop during the move"},
                [](Harness&) {}},
               5.0);
}

// The next view's files cannot be written: the views folder is, for a while, a plain file (a
// plain file at the view's ".tmp" name would not do: commit_view removes such debris first, and
// as root no permission stops it).
TEST(ScanEngineFaults, StorageFailure) {
  REQUIRE_GL();
  fs::path views, aside;
  RunFaultCase({[&](Harness& h) {
                  const std::string id = h.engine->scans().front().id;
                  views = h.engine->journal().scan_dir(id) / "views";
                  aside = views.string() + ".aside";
                  fs::rename(views, aside);
                  std::ofstream(views) << "not a folder\n";
                },
                {},
                {"fault: storage: cannot make '"},
                [&](Harness&) {
                  fs::remove(views);
                  fs::rename(aside, views);
                }});
}

// The server drops every connection once, mid-scan: the request that meets the closed socket is
// made again on a new connection, and the scan completes as if nothing had happened.
TEST(ScanEngineFaults, DroppedConnectionIsTakenAgain) {
  REQUIRE_GL();
  Harness h(kTimeScale);
  ScanEngine& e = *h.engine;
  const std::string id = e.create(listed_spec(listed_views()), "drop.toml");
  h.rec.arm(id, 1);
  e.start(id);
  ASSERT_TRUE(h.rec.wait_held());
  h.sim.server().drop_connections();
  h.rec.release();
  ASSERT_TRUE(h.rec.wait_state(id, ScanState::completed));
  e.wait_idle();
  const ScanInfo done = e.info(id);
  EXPECT_EQ(done.views_done, 6);
  EXPECT_EQ(done.message, "");
  EXPECT_EQ(h.rec.view_indices(id), (std::vector<int>{0, 1, 2, 3, 4, 5}));
}

// The lamp's controller fails (its Modbus unit answers with a device failure): paused, named.
TEST(ScanEngineFaults, LampFault) {
  REQUIRE_GL();
  RunFaultCase({[](Harness& h) { h.sim.server().lamp_fault(true); },
                {},
                {"fault: light: "},
                [](Harness& h) { h.sim.server().lamp_fault(false); }});
}

// The camera delivers no frames: each capture times out; paused, named; reopened on resume.
TEST(ScanEngineFaults, CameraTimeout) {
  REQUIRE_GL();
  RunFaultCase({[](Harness& h) { h.sim.server().camera_fault(true); },
                {},
                {"fault: camera: the virtual camera delivered no frame within"},
                [](Harness& h) { h.sim.server().camera_fault(false); }});
}

// Manual control while no scan runs: home, jog (by the gantry's safety, never past a soft limit),
// a capture at the present pose, the e-stop latch and its clear; all but the e-stop refused while
// a scan runs.
// A bracket whose shortest exposure still clips the brightest pixels takes shorter ones, a step
// apart, until none clips: a specular peak is measured, not lost.
TEST(ScanEngine, BracketExtendsWhilePixelsSaturate) {
  REQUIRE_GL();
  Harness h;
  ScanEngine& e = *h.engine;
  e.home();
  const rig::HdrCapture first = e.capture({});
  const float brightest = *std::max_element(first.image.radiance.begin(), first.image.radiance.end());
  ASSERT_GT(brightest, 0.0f);
  // The middle exposure at which the brightest pixel reads twice the clipping level at the
  // bracket's shortest (1/16 of it) and half of it one step (x4) shorter.
  ASSERT_GT(first.bracket.front().max_value, 0);
  const double clip = 0.95 * first.bracket.front().max_value;
  rig::HdrSettings s;
  s.exposure = 32 * clip / brightest;
  s.extend = 0;
  const rig::HdrCapture clipped = e.capture(s);
  const auto saturated = [](const rig::HdrCapture& c) {
    return std::count_if(c.image.flags.begin(), c.image.flags.end(),
                         [](std::uint8_t f) { return (f & gd::kHdrSaturated) != 0; });
  };
  EXPECT_GT(saturated(clipped), 0);
  EXPECT_EQ(clipped.exposures.size(), 5u);
  s.extend = 3;
  const rig::HdrCapture extended = e.capture(s);
  EXPECT_EQ(saturated(extended), 0);
  ASSERT_EQ(extended.exposures.size(), 6u) << "one shorter exposure suffices";
  EXPECT_EQ(extended.darks.size(), 6u);
  EXPECT_NEAR(extended.exposures[5], extended.exposures[0] / 4, 1e-12);
  const float peak = *std::max_element(extended.image.radiance.begin(), extended.image.radiance.end());
  EXPECT_NEAR(peak / brightest, 1.0, 0.05) << "the peak, measured at a quarter of the clipping level";
  s.frames = 13;
  EXPECT_THROW(e.capture(s), std::invalid_argument) << "13 frames and 3 more exceed the 15 a bracket may take";
}

TEST(ScanEngine, ManualControlWhileIdle) {
  REQUIRE_GL();
  Harness h;
  ScanEngine& e = *h.engine;
  e.home();
  const gd::Joints homed = h.sim.server().joints();
  e.jog("turntable", 10 * kDeg);
  EXPECT_NEAR(h.sim.server().joints().turntable - homed.turntable, 10 * kDeg, 1e-3);
  const std::size_t targets = h.sim.server().received_targets().size();
  try {
    e.jog("camera_arm", 200 * kDeg);
    FAIL() << "jogged past the soft limit";
  } catch (const gd::AxisFault& f) {
    EXPECT_TRUE(Contains(f.what(), "beyond the soft limits")) << f.what();
  }
  EXPECT_EQ(h.sim.server().received_targets().size(), targets) << "a refused jog reached the wire";
  EXPECT_THROW(e.jog("elbow", 1 * kDeg), ScanError);
  EXPECT_THROW(e.jog("turntable", std::nan("")), gd::AxisFault);
  const rig::HdrCapture c = e.capture({});
  EXPECT_EQ(c.exposures.size(), 5u);
  EXPECT_EQ(c.darks.size(), 5u);  // the Modbus lamp switches off
  EXPECT_EQ(c.image.width, 320);
  EXPECT_EQ(c.image.height, 240);
  EXPECT_GT(c.valid_fraction, 0.05);  // the lit object; the black background is below the noise floor
  e.estop();
  try {
    e.jog("turntable", 1 * kDeg);
    FAIL() << "moved while e-stopped";
  } catch (const gd::AxisFault& f) {
    EXPECT_TRUE(Contains(f.what(), "e-stopped")) << f.what();
  }
  e.clear();
  e.home();
  e.jog("turntable", -5 * kDeg);
  EXPECT_NEAR(h.sim.server().joints().turntable - homed.turntable, -5 * kDeg, 1e-3);

  const std::string id = e.create(planned_spec(4), "manual.toml");
  h.rec.arm(id, 0);
  e.start(id);
  ASSERT_TRUE(h.rec.wait_held());
  EXPECT_THROW(e.jog("turntable", 1 * kDeg), ScanError);
  EXPECT_THROW(e.capture({}), ScanError);
  EXPECT_THROW(e.clear(), ScanError);
  h.rec.release();
  ASSERT_TRUE(h.rec.wait_state(id, ScanState::completed));
}

// --- a full disk ----------------------------------------------------------------------------

// The disk fills while view 1 is being committed: view 2's row cannot be journalled, nor the
// pause that follows. The scan is paused (held in memory, said by storage_fault()), the engine
// goes on answering; once space returns the pause is journalled, and a resume takes every view
// exactly once.
TEST(ScanEngineFaults, AFullDiskAtAViewsRowPausesTheScanAndLosesNothing) {
  REQUIRE_GL();
  gonio::test::SmallJournalDisk disk;
  REQUIRE_SMALL_DISK(disk);
  Harness h(kTimeScale, disk.state.at);
  ScanEngine& e = *h.engine;
  const std::string id = e.create(listed_spec(listed_views()), "disk.toml");
  h.rec.arm(id, 1);
  e.start(id);
  ASSERT_TRUE(h.rec.wait_held());
  disk.fill();
  h.rec.release();
  ASSERT_TRUE(h.rec.wait_state(id, ScanState::paused));
  e.wait_idle();
  const ScanInfo paused = e.info(id);
  EXPECT_EQ(paused.state, ScanState::paused);
  EXPECT_TRUE(paused.message.starts_with("fault: storage: journalling view 2 failed: ")) << paused.message;
  EXPECT_TRUE(Contains(paused.message, "database or disk is full")) << paused.message;
  EXPECT_EQ(paused.views_done, 2);
  const std::string fault = e.storage_fault();
  EXPECT_TRUE(Contains(fault, "database or disk is full") && Contains(fault, id)) << fault;
  EXPECT_EQ(e.journal().scan(id)->state, "running");  // the pause is not on disk yet
  EXPECT_THROW(e.resume(id), JournalError);           // nor can a resume be: nothing changes
  EXPECT_EQ(e.info(id).state, ScanState::paused);

  disk.free();
  ASSERT_TRUE(poll_until([&] { return e.storage_fault().empty(); }));
  EXPECT_EQ(e.journal().scan(id)->state, "paused");
  e.resume(id);
  ASSERT_TRUE(h.rec.wait_state(id, ScanState::completed));
  e.wait_idle();
  ExpectIndices(e.views(id), 6);
  EXPECT_EQ(static_cast<int>(view_folders(e.journal(), id).size()), 6);
}

// The disk fills after the last view of one scan is committed, with another queued behind it:
// the first's outcome (completed) and the second's start (running) cannot be journalled. Both are
// held: the first completed, the second paused naming the fault. goniod stopped meanwhile and
// started once space has returned goes on with nothing lost: the first completed, the second
// run to its end.
TEST(ScanEngineFaults, AFullDiskAtAnOutcomeAndAStartHoldsBothStatesUntilARestart) {
  REQUIRE_GL();
  gonio::test::SmallJournalDisk disk;
  REQUIRE_SMALL_DISK(disk);
  Harness h(kTimeScale, disk.state.at);
  const std::string first = h.engine->create(listed_spec(listed_views()), "first.toml");
  const std::string second = h.engine->create(listed_spec(listed_views()), "second.toml");
  h.rec.arm(first, 5);
  h.engine->start(first);
  ASSERT_TRUE(h.rec.wait_held());
  h.engine->start(second);
  disk.fill();
  h.rec.release();
  ASSERT_TRUE(h.rec.wait_state(first, ScanState::completed));
  ASSERT_TRUE(h.rec.wait_state(second, ScanState::paused));
  h.engine->wait_idle();
  EXPECT_EQ(h.engine->info(first).state, ScanState::completed);
  const ScanInfo held = h.engine->info(second);
  EXPECT_TRUE(held.message.starts_with("fault: storage: ")) << held.message;
  EXPECT_EQ(held.views_done, 0);
  const std::string fault = h.engine->storage_fault();
  EXPECT_TRUE(Contains(fault, first) && Contains(fault, second)) << fault;
  EXPECT_EQ(h.engine->journal().scan(first)->state, "running");
  EXPECT_EQ(h.engine->journal().scan(second)->state, "queued");

  h.restart([&] { disk.free(); });  // stopped while the disk was full, started once it is not
  ASSERT_TRUE(h.rec.wait_state(second, ScanState::completed));
  h.engine->wait_idle();
  EXPECT_EQ(h.engine->info(first).state, ScanState::completed);
  ExpectIndices(h.engine->views(first), 6);
  ExpectIndices(h.engine->views(second), 6);
  EXPECT_TRUE(h.engine->storage_fault().empty());
}

}  // namespace
}  // namespace gonio::daemon
