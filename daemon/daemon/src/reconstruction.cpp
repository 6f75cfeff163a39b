#include "gonio/daemon/reconstruction.h"

#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <set>

#include <nlohmann/json.hpp>

#include "gonio/base/input.h"
#include "gonio/base/log.h"
#include "gonio/fit/image_files.h"
#include "gonio/fit/results.h"
#include "gonio/fit/sample_file.h"
#include "gonio/rig/rig.h"
#include "gonio/rig/rig_views.h"

namespace gonio::daemon {

namespace fs = std::filesystem;
namespace gp = gonio::planner;

std::string ReconstructionOptions::validate() const {
  if (atlas < 16 || atlas > 4096) return "atlas must lie in [16, 4096]";
  if (auto why = fit.validate(); !why.empty()) return why;
  return resample.validate();
}

namespace {

fs::path view_folder(const fs::path& scan_dir, int index) {
  char name[16];
  std::snprintf(name, sizeof name, "%04d", index);
  return scan_dir / "views" / name;
}

}  // namespace

struct Reconstruction::Impl {
  ScanSpec spec;
  fs::path scan_dir, dir;
  ReconstructionOptions options;
  gp::PreparedObject object;
  double radius_m = 0.0;
  int channels = 0;  // of the first view sampled; 0 before
  fit::SampleSet samples;
  std::optional<fit::SvbrdfFit> fit;
  std::shared_ptr<spdlog::logger> log = base::logger("fit");

  fs::path samples_file() const { return dir / "samples.bin"; }

  // What the planner expected of the surface after a view (its view.json), for the report's
  // plot; read once per view. NaN and empty where the file does not say.
  mutable std::map<int, fit::PlannedMetrics> planned;
  const fit::PlannedMetrics& planned_metrics(int view) const {
    if (auto it = planned.find(view); it != planned.end()) return it->second;
    fit::PlannedMetrics p;
    try {
      std::ifstream in(view_folder(scan_dir, view) / "view.json");
      const nlohmann::json metrics = nlohmann::json::parse(in).value("metrics", nlohmann::json::object());
      p.median_log10_cov = metrics.value("median_log10_cov", p.median_log10_cov);
      p.rank_fraction = metrics.value("rank_fraction", p.rank_fraction);
    } catch (const nlohmann::json::exception& e) {
      log->warn("view {}: no planner metrics for the report's plot ({})", view, e.what());
    }
    return planned.emplace(view, std::move(p)).first->second;
  }

  [[noreturn]] void fail(int index, const std::string& what) const {
    throw ReconstructionError("view " + std::to_string(index) + " of " + scan_dir.string() + ": " + what);
  }

  void write_results() const {
    fit::write_results(dir, object, *fit, samples, spec.planner.beta,
                       [this](int view) { return planned_metrics(view); });
  }
};

Reconstruction::Reconstruction(const ScanSpec& spec, fs::path scan_dir, ReconstructionOptions options)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  if (auto why = options.validate(); !why.empty()) throw ReconstructionError("fit options: " + why);
  m.spec = spec;
  m.scan_dir = std::move(scan_dir);
  m.dir = m.scan_dir / "fit" / (options.folder.empty() ? std::to_string(options.atlas) : options.folder);
  m.options = options;
  try {
    geometry::LoadedObject loaded = geometry::load_object(spec.object);
    m.radius_m = loaded.radius;
    const std::vector<double> beta = spec.planner.beta;
    m.object = gp::prepare_object(std::move(loaded.mesh),
                                  {.resolution = options.atlas, .uv = spec.planner.uv, .charts = options.charts},
                                  std::make_shared<gp::LafortuneModel>(), beta);
  } catch (const std::exception& e) {
    throw ReconstructionError("the scan's object: " + std::string(e.what()));
  }
  if (!(m.radius_m > 0)) throw ReconstructionError("the scan's object has no size: give radius_mm in [object]");
  std::error_code ec;
  fs::create_directories(m.dir, ec);
  if (ec) throw ReconstructionError("cannot make " + m.dir.string() + ": " + ec.message());
  // The samples hold where the object stood and how they were taken: a spec whose object has
  // changed since (a placement measured after the scan, another size), or other resampling
  // options, has them made again from the frames.
  const fs::path made_for = m.dir / "samples.json";
  const fit::ResampleOptions& ro = options.resample;
  const nlohmann::json key = {{"object",
                               {{"mesh", spec.object.mesh},
                                {"units", base::enum_name(spec.object.units)},
                                {"up", base::enum_name(spec.object.up)},
                                {"turn_rad", spec.object.turn},
                                {"radius_m", spec.object.radius},
                                {"offset_m", to_json(spec.object.offset)}}},
                              {"resample",
                               {{"max_angle_rad", ro.max_angle},
                                {"edge_margin", ro.edge_margin},
                                {"cubic", ro.cubic},
                                {"lookup_tolerance", ro.lookup_tolerance},
                                {"noise_floor", ro.noise_floor}}}};
  bool same = false;
  try {
    same = fs::exists(made_for) &&
           base::read_json_file(made_for.string(), [](const base::JsonPath&) { return std::string("a key"); }) == key;
  } catch (const std::exception& e) {
    m.log->warn("{}: {}", made_for.string(), e.what());
  }
  if (fs::exists(m.samples_file()) && !same) {
    m.log->info("{}: samples made for another object or resampling ({} says which); resampling",
                m.samples_file().string(), made_for.string());
    fs::remove(m.samples_file());
  }
  try {
    base::write_json_file(made_for.string(), key);
  } catch (const std::exception& e) {
    throw ReconstructionError(e.what());
  }
  if (fs::exists(m.samples_file())) {
    try {
      m.samples = fit::read_samples(m.samples_file());
      if (m.samples.texels != m.object.atlas.texels.size()) {
        m.log->info("{}: samples made for another atlas; resampling", m.samples_file().string());
        fs::remove(m.samples_file());
        m.samples = {};
      } else {
        m.channels = m.samples.channels;
        if (!m.samples.note.empty()) m.log->warn("{}: {}", m.samples_file().string(), m.samples.note);
      }
    } catch (const fit::SampleFileError& e) {
      // Nothing is lost: the frames are on disk. Start the samples again from them.
      m.log->warn("{}; resampling every view", e.what());
      fs::remove(m.samples_file());
      m.samples = {};
    }
  }
  if (m.samples.view_begin.empty()) m.samples.view_begin.push_back(0);
}

Reconstruction::~Reconstruction() = default;

std::vector<int> Reconstruction::sampled_views() const {
  return impl_->samples.views;
}
const fit::SvbrdfFit& Reconstruction::fit() const {
  if (!impl_->fit) throw ReconstructionError("nothing has been fitted yet");
  return *impl_->fit;
}
const gp::PreparedObject& Reconstruction::object() const {
  return impl_->object;
}
const fs::path& Reconstruction::fit_dir() const {
  return impl_->dir;
}

fit::ResampleStats Reconstruction::add_view(int index) {
  Impl& m = *impl_;
  fit::ResampleStats stats;
  for (int v : m.samples.views)
    if (v == index) return stats;
  const fs::path folder = view_folder(m.scan_dir, index);
  nlohmann::json meta;
  try {
    meta = base::read_json_file((folder / "view.json").string(),
                                [](const base::JsonPath&) { return std::string("a key"); });
  } catch (const std::exception& e) {
    m.fail(index, e.what());
  }
  if (!meta.contains("calibration"))
    m.fail(index, "no camera calibration (give [camera] calibration in the rig file; gonio rig calibrate makes it)");
  drivers::CameraCalibration cal;
  fit::ViewGeometry g;
  try {
    cal = rig::calibration_from_json(meta.at("calibration"));
    g.intensity = meta.at("light_w_sr").get<double>();
    // The rig's positions are from its centre; the mesh's frame is centred on the object.
    const geometry::ObjectFrame frame{m.radius_m, m.spec.object.offset};
    g.light = frame.point(base::read_vec(meta.at("light_in_object_m"), "light_in_object_m"));
    g.camera = frame.camera(rig::pinhole(cal), base::read_vec(meta.at("camera_in_object_m"), "camera_in_object_m"));
  } catch (const std::exception& e) {
    m.fail(index, "view.json: " + std::string(e.what()));
  }
  if (!(g.intensity > 0))
    m.fail(index, "the light's intensity is not calibrated (give [light] intensity_w_sr in the rig file)");
  if (!(cal.counts_per_radiance > 0))
    m.fail(index, "the camera's radiometric scale is not calibrated (counts_per_radiance)");
  g.metres_per_unit = m.radius_m;

  fit::ExrImage exr;
  try {
    exr = fit::read_exr((folder / "radiance.exr").string());
  } catch (const std::exception& e) {
    m.fail(index, e.what());
  }
  fit::RadianceImage img;
  img.width = exr.width;
  img.height = exr.height;
  const std::vector<float>* valid = exr.find("valid");
  std::vector<const std::vector<float>*> planes;
  if (auto* y = exr.find("Y"))
    planes = {y};
  else if (exr.find("R") && exr.find("G") && exr.find("B"))
    planes = {exr.find("R"), exr.find("G"), exr.find("B")};
  if (planes.empty() || !valid) m.fail(index, "radiance.exr has neither Y nor R, G, B with valid");
  img.channels = static_cast<int>(planes.size());
  if (m.channels && m.channels != img.channels)
    m.fail(index,
           "its frame has " + std::to_string(img.channels) + " channels, the scan's " + std::to_string(m.channels));
  const std::size_t n = static_cast<std::size_t>(img.width) * img.height;
  img.values.resize(n * img.channels);
  img.valid.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    img.valid[i] = (*valid)[i] == 1.0f;
    for (int c = 0; c < img.channels; ++c) {
      const float v = (*planes[c])[i];
      if (!std::isfinite(v)) img.valid[i] = 0;
      img.values[i * img.channels + c] = static_cast<float>(v / cal.counts_per_radiance_of(c, img.channels));
    }
  }
  std::vector<fit::Sample> s;
  try {
    s = fit::resample_view(m.object.atlas.texels, *m.object.surface.visibility, g, img, m.options.resample, &stats);
  } catch (const std::invalid_argument& e) {
    m.fail(index, e.what());
  }
  try {
    fit::append_samples(m.samples_file(), m.object.atlas.texels.size(), img.channels, index, s);
  } catch (const fit::SampleFileError& e) {
    m.fail(index, e.what());
  }
  m.channels = img.channels;
  m.samples.channels = img.channels;
  m.samples.texels = m.object.atlas.texels.size();
  m.samples.views.push_back(index);
  m.samples.samples.insert(m.samples.samples.end(), s.begin(), s.end());
  m.samples.view_begin.push_back(m.samples.samples.size());
  if (s.empty())
    m.log->warn("view {}: no valid sample ({} texels seen and lit, {} on invalid pixels, {} dark)", index,
                stats.seen_and_lit, stats.invalid, stats.dark);
  return stats;
}

int Reconstruction::add_views() {
  int added = 0;
  std::error_code ec;
  std::vector<int> indices;
  for (const auto& e : fs::directory_iterator(impl_->scan_dir / "views", ec)) {
    const std::string name = e.path().filename().string();
    if (name.size() == 4 && std::all_of(name.begin(), name.end(), ::isdigit)) indices.push_back(std::stoi(name));
  }
  std::sort(indices.begin(), indices.end());
  for (int i : indices) {
    const auto before = impl_->samples.views.size();
    add_view(i);
    added += impl_->samples.views.size() > before;
  }
  return added;
}

const fit::SvbrdfFit& Reconstruction::refit() {
  Impl& m = *impl_;
  if (m.samples.samples.empty()) throw ReconstructionError("no samples to fit in " + m.scan_dir.string());
  const auto t = std::chrono::steady_clock::now();
  fit::SvbrdfFit next = fit::fit_svbrdf(m.samples.samples, m.object.atlas.texels.size(), m.channels, m.options.fit,
                                        m.fit ? &*m.fit : nullptr);
  m.fit = std::move(next);
  m.write_results();
  m.log->info("fitted {} of {} texels ({} through their clusters) to {} clusters from {} samples in {:.2f} s",
              m.fit->fitted(), m.object.atlas.texels.size(), m.fit->fitted() - m.fit->fitted_alone(),
              m.fit->clusters.size(), m.samples.samples.size(),
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count());
  return *m.fit;
}

fit::SvbrdfFit Reconstruction::fit_through(int view) const {
  const Impl& m = *impl_;
  std::vector<fit::Sample> upto;
  for (std::size_t k = 0; k < m.samples.views.size(); ++k)
    if (m.samples.views[k] <= view) {
      const auto s = m.samples.of_view(k);
      upto.insert(upto.end(), s.begin(), s.end());
    }
  return fit::fit_svbrdf(upto, m.object.atlas.texels.size(), std::max(1, m.channels), m.options.fit);
}

namespace {

class FitProcessor final : public ViewProcessor {
 public:
  FitProcessor(fs::path state_dir, ReconstructionOptions options)
      : state_dir_(std::move(state_dir)), options_(std::move(options)) {}
  // A view that cannot be fitted (no calibration, a broken file) stops this scan's fit, said
  // once; the scan goes on capturing, and `gonio fit` can fit it later.
  void process(const std::string& scan, int index, const rig::HdrCapture&, const fs::path&) override {
    std::lock_guard lock(mutex_);
    if (given_up_.contains(scan)) return;
    try {
      auto& r = scans_[scan];
      if (!r) {
        const fs::path dir = state_dir_ / "scans" / scan;
        r = std::make_unique<Reconstruction>(ScanSpec::load(dir / "scan.toml"), dir, options_);
        r->add_views();  // views committed before a restart
      }
      r->add_view(index);
      r->refit();
    } catch (const std::exception& e) {
      log_->error("scan {}: no fit from view {} on: {}", scan, index, e.what());
      given_up_.insert(scan);
      scans_.erase(scan);
    }
  }

 private:
  fs::path state_dir_;
  ReconstructionOptions options_;
  std::mutex mutex_;
  std::map<std::string, std::unique_ptr<Reconstruction>> scans_;
  std::set<std::string> given_up_;
  std::shared_ptr<spdlog::logger> log_ = base::logger("fit");
};

}  // namespace

std::shared_ptr<ViewProcessor> make_fit_processor(const fs::path& state_dir, ReconstructionOptions options) {
  if (auto why = options.validate(); !why.empty()) throw std::invalid_argument("fit options: " + why);
  return std::make_shared<FitProcessor>(state_dir, std::move(options));
}

}  // namespace gonio::daemon
