#include "gonio/bench/bench.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <map>
#include <mutex>
#include <numbers>
#include <random>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "bench_plot.h"
#include "gonio/base/errors.h"
#include "gonio/base/log.h"
#include "gonio/daemon/reconstruction.h"
#include "gonio/daemon/scan_engine.h"
#include "gonio/daemon/scan_spec.h"
#include "gonio/fit/fit.h"
#include "gonio/gpu/renderer.h"
#include "gonio/rig/rig.h"
#include "gonio/rig/rig_reachability.h"
#include "gonio/sim/in_process.h"
#include "gonio/sim/material_config.h"
#include "gonio/sim/scene.h"
#include "gonio/sim/virtual_camera.h"

namespace gonio::bench {

namespace {
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
constexpr double kPi = std::numbers::pi;
constexpr double kMirrorDegrees[] = {10, 30, 50, 65};
// Dense samples of the truth for its floor: this many random reachable poses per texel.
constexpr int kFloorPoses = 256;

double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Uniform on the unit sphere from the generator's raw bits (the same on every platform).
Eigen::Vector3d random_direction(std::mt19937_64& rng) {
  auto unit = [&] { return static_cast<double>(rng() >> 11) * 0x1.0p-53; };
  const double z = 2 * unit() - 1, phi = 2 * kPi * unit(), r = std::sqrt(std::max(0.0, 1 - z * z));
  return {r * std::cos(phi), r * std::sin(phi), z};
}

// `count` (camera, light) poses the gantry reaches, drawn from `seed`.
std::vector<drivers::RigPose> reachable_poses(const drivers::RigConfig& rig, int count, std::uint64_t seed) {
  const rig::RigReachability reach(rig);
  std::mt19937_64 rng(seed);
  std::vector<drivers::RigPose> out;
  for (int tries = 0; static_cast<int>(out.size()) < count; ++tries) {
    if (tries > 1000 * count) throw base::ConfigError("the rig reaches too few random views for the held-out pairs");
    const planner::View v{random_direction(rng), random_direction(rng)};
    if (auto j = reach.joints(v)) out.push_back(reach.kinematics().forward(*j));
  }
  return out;
}

// A radiance image reduced (or widened) to `channels` values a pixel.
std::vector<float> in_channels(const std::vector<float>& image, int from, int to) {
  if (from == to) return image;
  const std::size_t n = image.size() / from;
  std::vector<float> out(n * to);
  for (std::size_t p = 0; p < n; ++p)
    for (int c = 0; c < to; ++c)
      out[p * to + c] = from == 3 ? (image[3 * p] + image[3 * p + 1] + image[3 * p + 2]) / 3.0f : image[p];
  return out;
}

// What every cell of one material shares: the truth at the held-out poses, and the best fit of
// the model to the truth sampled densely (its floor), on the reconstruction's atlas.
struct MaterialTruth {
  std::once_flag once;
  std::shared_ptr<const sim::SceneMaterial> material;
  std::vector<std::vector<float>> images;  // per held-out pose, the scene's channels
  int channels = 1;
  fit::SvbrdfFit floor;
  std::string failure;
};

// The truth sampled at every texel from many reachable poses, noiseless: what a scan of endless
// views would give the fit. The texels' own frames as the fit's samples have them; the truth's
// in the simulator's frame.
std::vector<fit::Sample> dense_samples(const planner::PreparedObject& obj, const sim::SceneMaterial& material,
                                       const std::vector<drivers::RigPose>& poses, double radius, int channels) {
  std::vector<fit::Sample> out;
  for (std::size_t i = 0; i < obj.atlas.texels.size(); ++i) {
    const geometry::Texel& t = obj.atlas.texels[i];
    const sim::Brdf& truth = material.at(t.position);
    Eigen::Vector3d st, sb;
    sim::surface_frame(t.normal, st, sb);
    for (const auto& pose : poses) {
      const Eigen::Vector3d wi = (pose.light_in_object / radius - t.position).normalized();
      const Eigen::Vector3d wo = (pose.camera_in_object / radius - t.position).normalized();
      const double ci = wi.dot(t.normal), co = wo.dot(t.normal);
      if (ci <= 0.05 || co <= 0.05) continue;
      const sim::Rgb f = truth.value({wi.dot(st), wi.dot(sb), ci}, {wo.dot(st), wo.dot(sb), co});
      fit::Sample s;
      s.texel = static_cast<std::uint32_t>(i);
      const Eigen::Vector3d li(wi.dot(t.tangent), wi.dot(t.bitangent), ci),
          lo(wo.dot(t.tangent), wo.dot(t.bitangent), co);
      for (int k = 0; k < 3; ++k) {
        s.wi[k] = static_cast<float>(li[k]);
        s.wo[k] = static_cast<float>(lo[k]);
      }
      for (int c = 0; c < channels; ++c)
        s.value[c] = static_cast<float>(channels == 1 ? (f[0] + f[1] + f[2]) / 3 : f[c]);
      s.weight = static_cast<float>(ci * co);
      out.push_back(s);
    }
  }
  return out;
}

// Per-texel parameter maps of a fit's lobe j for the renderer, with channel c's diffuse (or the
// mean) for the first lobe, none for the others; unfitted texels the paper's beta on the first.
std::vector<float> fit_maps(const planner::PreparedObject& obj, const fit::SvbrdfFit& f, int c, std::size_t j) {
  const int R = obj.atlas.resolution;
  std::vector<float> maps(static_cast<std::size_t>(R) * R * 4, 0.0f);
  for (std::size_t i = 0; i < obj.atlas.texels.size(); ++i) {
    const std::size_t at = (static_cast<std::size_t>(obj.atlas.texels[i].y) * R + obj.atlas.texels[i].x) * 4;
    if (!f.is_fitted(i)) {
      const std::array<double, 4> none{0.0, 0.0, 0.0, 1.0};
      const double* b = j == 0 ? planner::kPaperBeta : none.data();
      for (int k = 0; k < 4; ++k) maps[at + k] = static_cast<float>(b[k]);
      continue;
    }
    const auto beta = f.beta(i, j);
    for (int k = 0; k < 4; ++k) maps[at + k] = static_cast<float>(beta[k]);
    if (j == 0 && c >= 0) maps[at] = f.rho(i, c);
  }
  return maps;
}

// The fit rendered at a pose, `channels` values a pixel; the masks from the first channel. The
// renderer draws one lobe a pass; radiance is linear in the BRDF, so the passes add up.
gpu::RenderedImage render_fit(gpu::Renderer& renderer, const planner::PreparedObject& obj, const fit::SvbrdfFit& f,
                              int channels, const gpu::PinholeCamera& camera, const gpu::PointLight& light) {
  gpu::RenderedImage out;
  const std::size_t lobes = std::max<std::size_t>(1, f.max_lobes());
  for (int c = 0; c < channels; ++c)
    for (std::size_t j = 0; j < lobes; ++j) {
      renderer.set_parameters(fit_maps(obj, f, channels == 1 ? -1 : c, j));
      gpu::RenderedImage img = renderer.render(camera, light);
      if (c == 0 && j == 0) {
        out = img;
        out.radiance.assign(img.radiance.size() * channels, 0.0f);
      }
      for (std::size_t p = 0; p < img.radiance.size(); ++p) out.radiance[p * channels + c] += img.radiance[p];
    }
  return out;
}

class Bench {
 public:
  Bench(const BenchOptions& o)
      : o_(o), rig_(drivers::RigConfig::load(o.rig_file)), sim_(sim::SimConfig::load(o.rig_file)) {
    sim_.scene.mesh = o.mesh;
    sim_.scene.up = o.up;
    sim_.scene.turn = 0;
    sim_.scene.offset = Eigen::Vector3d::Zero();
    if (o.colour) rig_.camera.format = drivers::PixelFormat::rgb16;
    for (const auto& spec : o.materials) {
      auto t = std::make_unique<MaterialTruth>();
      t->material = sim::material_from_spec(spec);
      truths_.push_back(std::move(t));
    }
    held_out_ = reachable_poses(rig_, o.held_out, o.held_out_seed);
    floor_poses_ = reachable_poses(rig_, kFloorPoses, o.held_out_seed + 0x9e3779b97f4a7c15ull);
  }

  const std::vector<drivers::RigPose>& held_out() const { return held_out_; }

  Cell run(std::size_t material, planner::Strategy strategy, int views, std::uint64_t seed) {
    Cell cell;
    cell.material = o_.materials[material];
    cell.strategy = strategy;
    cell.views = views;
    cell.seed = seed;
    try {
      measure(material, cell);
    } catch (const std::exception& e) {
      cell.failure = e.what();
      log_->warn("bench cell {} {} {} views seed {}: {}", cell.material, base::enum_name(strategy), views, seed,
                 e.what());
    }
    return cell;
  }

 private:
  void measure(std::size_t m, Cell& cell) {
    MaterialTruth& truth = *truths_[m];
    sim::SimConfig simc = sim_;
    simc.scene.material = truth.material;
    const fs::path state = o_.out / "cells" /
                           (std::to_string(m) + "-" + std::string(base::enum_name(cell.strategy)) + "-" +
                            std::to_string(cell.views) + "-" + std::to_string(cell.seed));
    fs::remove_all(state);
    daemon::ReconstructionOptions ro;
    ro.atlas = o_.atlas;
    std::string id;
    {
      sim::InProcessSim sim(rig_, simc, o_.time_scale);
      daemon::EngineOptions eo;
      eo.state_dir = state;
      eo.processor = daemon::make_fit_processor(state, ro);
      eo.on_view = [&](const daemon::ViewReport& v) {
        cell.motion_seconds += v.move_seconds * o_.time_scale;  // the simulated rig's time
        cell.capture_seconds += v.capture_seconds;
      };
      daemon::ScanEngine engine(std::make_unique<rig::Rig>(sim.rig(), sim.devices()), std::move(eo));
      std::ostringstream spec;
      spec << "[object]\nmesh = " << nlohmann::json(simc.scene.mesh).dump() << "\nup = \""
           << base::enum_name(simc.scene.up) << "\"\nradius_mm = " << simc.scene.radius * 1000
           << "\n[planner]\nseed = " << cell.seed << "\nstrategy = \"" << base::enum_name(cell.strategy)
           << "\"\n[budget]\nviews = " << cell.views << "\n";
      id = engine.create(spec.str());
      engine.start(id);
      engine.wait_idle();
      const daemon::ScanInfo info = engine.info(id);
      if (info.state != daemon::ScanState::completed || info.views_done != cell.views)
        throw std::runtime_error("the scan ended " + std::string(base::enum_name(info.state)) + " after " +
                                 std::to_string(info.views_done) + " views: " + info.message);
    }
    const fs::path scan_dir = state / "scans" / id;
    daemon::Reconstruction r(daemon::ScanSpec::load(scan_dir / "scan.toml"), scan_dir, ro);
    r.add_views();
    const auto fit_start = Clock::now();
    const fit::SvbrdfFit& f = r.refit();
    cell.fit_seconds = seconds_since(fit_start);
    const planner::PreparedObject& obj = r.object();
    std::call_once(truth.once, [&] { prepare_truth(truth, simc, obj, f.channels, ro.fit); });
    if (!truth.failure.empty()) throw std::runtime_error(truth.failure);
    score(truth, obj, f, cell);
    if (!o_.keep_scans) fs::remove_all(state);
  }

  void prepare_truth(MaterialTruth& truth, const sim::SimConfig& simc, const planner::PreparedObject& obj, int channels,
                     const fit::FitOptions& fo) {
    try {
      {
        sim::Scene scene(simc);
        truth.channels = scene.channels();
        for (const auto& pose : held_out_)
          truth.images.push_back(scene.radiance(pose, 1.0, rig_.camera.width, rig_.camera.height));
      }
      const auto samples = dense_samples(obj, *truth.material, floor_poses_, simc.scene.radius, channels);
      // Least squares in the BRDF itself, as the re-render error counts it (not relative to
      // each value, as a scan's noise is): the model's best in the error's own terms.
      fit::FitOptions floor_options = fo;
      floor_options.relative_noise = 0;
      floor_options.huber = 1e9;
      truth.floor = fit::fit_svbrdf(samples, obj.atlas.texels.size(), channels, floor_options);
      log_->info("the floor of {}: {} of {} texels fitted to {} clusters from {} noiseless samples",
                 truth.material->description(), truth.floor.fitted(), truth.floor.texels(), truth.floor.clusters.size(),
                 samples.size());
      for (const auto& k : truth.floor.clusters)
        log_->info("  floor cluster: {} texels, rho_d {:.4f}, lobes (c_xy, c_z, N) {}", k.texels, k.diffuse[0],
                   fit::describe(k.lobes));
    } catch (const std::exception& e) {
      truth.failure = std::string("the truth of ") + truth.material->description() + ": " + e.what();
    }
  }

  void score(const MaterialTruth& truth, const planner::PreparedObject& obj, const fit::SvbrdfFit& f,
             Cell& cell) const {
    const int ch = f.channels;
    // Valid pixels: lit, on the object in both, and below what the bracket's shortest exposure
    // saturates at.
    const daemon::CaptureSpec capture;
    const sim::SensorModel sensor;
    const double shortest = rig_.camera.exposure / std::pow(capture.step, (capture.frames - 1) / 2.0 + capture.extend);
    const double saturation = sensor.full_well / (sensor.electrons_per_radiance_second * shortest);
    const double R = sim_.scene.radius;
    gpu::Renderer renderer(obj.mesh, obj.atlas);
    // Which pixels show fitted texels: white where fitted, black elsewhere.
    const int A = obj.atlas.resolution;
    std::vector<float> fitted_mask(static_cast<std::size_t>(A) * A * 4, 0.0f);
    for (std::size_t i = 0; i < obj.atlas.texels.size(); ++i)
      fitted_mask[(static_cast<std::size_t>(obj.atlas.texels[i].y) * A + obj.atlas.texels[i].x) * 4] =
          f.fitted_alone(i) ? 1.0f : 0.0f;
    struct Sums {
      double se = 0, se_floor = 0, sum = 0;
      std::size_t n = 0;
    } all, fitted;
    for (std::size_t v = 0; v < held_out_.size(); ++v) {
      const auto cam = gpu::PinholeCamera::looking_at(held_out_[v].camera_in_object / R, sim_.camera_fov,
                                                      rig_.camera.width, rig_.camera.height);
      const gpu::PointLight lamp{held_out_[v].light_in_object / R, sim_.lamp_intensity / (R * R)};
      renderer.set_parameters(fitted_mask);
      const auto mask = renderer.render(cam, lamp);
      const auto img = render_fit(renderer, obj, f, ch, cam, lamp);
      const auto best = render_fit(renderer, obj, truth.floor, ch, cam, lamp);
      const std::vector<float> want = in_channels(truth.images[v], truth.channels, ch);
      for (std::size_t p = 0; p < mask.radiance.size(); ++p) {
        if (!img.object[p] || img.shadow[p]) continue;
        for (int c = 0; c < ch; ++c) {
          const double t = want[p * ch + c];
          if (!(t > 0) || t >= saturation || !std::isfinite(img.radiance[p * ch + c])) continue;
          for (Sums* s : {&all, mask.radiance[p] > 0 ? &fitted : nullptr}) {
            if (!s) continue;
            s->se += std::pow(img.radiance[p * ch + c] - t, 2);
            s->se_floor += std::pow(best.radiance[p * ch + c] - t, 2);
            s->sum += t;
            ++s->n;
          }
        }
      }
    }
    auto relative = [](double se, const Sums& s) { return s.n ? std::sqrt(se / s.n) / (s.sum / s.n) : 0.0; };
    cell.error_all = relative(all.se, all);
    cell.floor_all = relative(all.se_floor, all);
    cell.error_fitted = relative(fitted.se, fitted);
    cell.floor_fitted = relative(fitted.se_floor, fitted);
    cell.pixels = all.n;
    cell.fitted_share = static_cast<double>(f.fitted_alone()) / std::max<std::size_t>(1, f.texels());
    cell.through_share = static_cast<double>(f.fitted() - f.fitted_alone()) / std::max<std::size_t>(1, f.texels());
    cell.clusters = f.clusters.size();
    cell.channels = ch;
    std::size_t largest = 0;
    for (std::size_t k = 0; k < f.clusters.size(); ++k)
      if (f.clusters[k].texels > f.clusters[largest].texels) largest = k;
    if (!f.clusters.empty()) {
      cell.lobe_n = f.clusters[largest].lobes.front().n;
      cell.lobes = f.clusters[largest].lobes.size();
    }

    // rho_d and the mirror direction, texel by texel.
    std::vector<double> rho;
    std::vector<std::vector<double>> mirror_fit(std::size(kMirrorDegrees)), mirror_truth(std::size(kMirrorDegrees)),
        mirror_err(std::size(kMirrorDegrees));
    for (std::size_t i = 0; i < obj.atlas.texels.size(); ++i) {
      if (!f.fitted_alone(i)) continue;
      const sim::Brdf& b = truth.material->at(obj.atlas.texels[i].position);
      // rho_d per channel in colour (the worst channel's error), the channels' mean in mono.
      if (const auto d = b.diffuse_term(); d && (*d)[0] + (*d)[1] + (*d)[2] > 0) {
        double worst = 0, fit_mean = 0;
        for (int c = 0; c < ch; ++c) fit_mean += f.rho(i, c) / ch;
        if (ch == 1) worst = std::abs(fit_mean / (((*d)[0] + (*d)[1] + (*d)[2]) / 3) - 1);
        for (int c = 0; c < ch && ch == 3; ++c)
          if ((*d)[c] > 0) worst = std::max(worst, std::abs(f.rho(i, c) / (*d)[c] - 1));
        rho.push_back(worst);
      }
      for (std::size_t a = 0; a < std::size(kMirrorDegrees); ++a) {
        const double th = kMirrorDegrees[a] * kPi / 180;
        const Eigen::Vector3d wi(std::sin(th), 0, std::cos(th)), wo(-std::sin(th), 0, std::cos(th));
        const sim::Rgb t = b.value(wi, wo);
        const double tv = (t[0] + t[1] + t[2]) / 3;
        const float wif[3] = {float(wi.x()), 0.0f, float(wi.z())}, wof[3] = {float(wo.x()), 0.0f, float(wo.z())};
        double fv = 0;
        for (int c = 0; c < ch; ++c) fv += f.value(i, c, wif, wof) / ch;
        mirror_fit[a].push_back(fv);
        mirror_truth[a].push_back(tv);
        if (tv > 0) mirror_err[a].push_back(fv / tv - 1);
      }
    }
    auto median = [](std::vector<double> v) {
      if (v.empty()) return 0.0;
      std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
      return v[v.size() / 2];
    };
    if (!rho.empty()) {
      std::sort(rho.begin(), rho.end());
      cell.rho_median = rho[rho.size() / 2];
      cell.rho_p90 = rho[rho.size() * 9 / 10];
    }
    for (std::size_t a = 0; a < std::size(kMirrorDegrees); ++a)
      cell.mirror.push_back({kMirrorDegrees[a], median(mirror_truth[a]), median(mirror_fit[a]), median(mirror_err[a])});
  }

  const BenchOptions& o_;
  drivers::RigConfig rig_;
  sim::SimConfig sim_;
  std::vector<std::unique_ptr<MaterialTruth>> truths_;
  std::vector<drivers::RigPose> held_out_, floor_poses_;
  std::shared_ptr<spdlog::logger> log_ = base::logger("bench");
};

nlohmann::json to_json(const Cell& c) {
  nlohmann::json mirror = nlohmann::json::array();
  for (const auto& m : c.mirror)
    mirror.push_back({{"degrees", m.degrees}, {"truth", m.truth}, {"fit", m.fit}, {"error", m.error}});
  nlohmann::json j = {
      {"material", c.material},
      {"strategy", base::enum_name(c.strategy)},
      {"views", c.views},
      {"seed", c.seed},
      {"error_all", c.error_all},
      {"error_fitted", c.error_fitted},
      {"floor_all", c.floor_all},
      {"floor_fitted", c.floor_fitted},
      {"pixels", c.pixels},
      {"fitted_share", c.fitted_share},
      {"through_clusters_share", c.through_share},
      {"clusters", c.clusters},
      {"channels", c.channels},
      {"lobe_n", c.lobe_n},
      {"lobes", c.lobes},
      {"mirror", mirror},
      {"seconds", {{"motion", c.motion_seconds}, {"capture", c.capture_seconds}, {"fit", c.fit_seconds}}}};
  if (c.rho_median >= 0) j["rho"] = {{"median", c.rho_median}, {"p90", c.rho_p90}};
  if (!c.failure.empty()) j["failure"] = c.failure;
  return j;
}
}  // namespace

std::string BenchOptions::validate() const {
  if (materials.empty()) return "--material: name one material at least";
  if (strategies.empty()) return "--strategy: name one strategy at least";
  for (auto s : strategies)
    if (s == planner::Strategy::views)
      return "--strategy: 'views' replays a list; the bench plans (planner, uniform, random, front)";
  if (views.empty()) return "--views: name one view count at least";
  for (int v : views)
    if (v < 1 || v > 200) return "--views: " + std::to_string(v) + " is out of range [1, 200]";
  if (seeds.empty()) return "--seeds: name one seed at least";
  // Two cells of one grid would share a folder.
  auto repeated = [](auto list) {
    std::sort(list.begin(), list.end());
    return std::adjacent_find(list.begin(), list.end()) != list.end();
  };
  if (repeated(materials)) return "--material: a material is named twice";
  if (repeated(strategies)) return "--strategy: a strategy is named twice";
  if (repeated(views)) return "--views: a view count is named twice";
  if (repeated(seeds)) return "--seeds: a seed is named twice";
  if (held_out < 1 || held_out > 256) return "--held-out: " + std::to_string(held_out) + " is out of range [1, 256]";
  if (atlas < 16 || atlas > 2048) return "--atlas: " + std::to_string(atlas) + " is out of range [16, 2048]";
  if (jobs < 1 || jobs > 64) return "--jobs: " + std::to_string(jobs) + " is out of range [1, 64]";
  if (!(time_scale > 0) || time_scale > 1e4) return "--time-scale must lie in (0, 10000]";
  if (out.empty()) return "--out: name a folder for bench.json and bench.png";
  return "";
}

std::vector<Cell> run_bench(const BenchOptions& o, const std::function<void(const BenchProgress&)>& progress) {
  if (auto why = o.validate(); !why.empty()) throw base::ConfigError(why);
  fs::create_directories(o.out);
  Bench bench(o);
  struct Task {
    std::size_t material;
    planner::Strategy strategy;
    int views;
    std::uint64_t seed;
  };
  std::vector<Task> tasks;
  for (std::size_t m = 0; m < o.materials.size(); ++m)
    for (auto s : o.strategies)
      for (int v : o.views)
        for (auto seed : o.seeds) tasks.push_back({m, s, v, seed});
  std::vector<Cell> cells(tasks.size());
  std::atomic<std::size_t> next{0};
  std::mutex mutex;
  int done = 0;
  const auto start = Clock::now();
  auto worker = [&] {
    for (std::size_t k; (k = next++) < tasks.size();) {
      cells[k] = bench.run(tasks[k].material, tasks[k].strategy, tasks[k].views, tasks[k].seed);
      std::lock_guard lock(mutex);
      ++done;
      if (progress) {
        const double elapsed = seconds_since(start);
        progress({done, static_cast<int>(tasks.size()), elapsed, elapsed / done * (tasks.size() - done), &cells[k]});
      }
    }
  };
  std::vector<std::thread> threads;
  for (int j = 0; j < std::min<int>(o.jobs, static_cast<int>(tasks.size())); ++j) threads.emplace_back(worker);
  for (auto& t : threads) t.join();

  nlohmann::json poses = nlohmann::json::array();
  for (const auto& p : bench.held_out())
    poses.push_back({{"camera_m", {p.camera_in_object.x(), p.camera_in_object.y(), p.camera_in_object.z()}},
                     {"light_m", {p.light_in_object.x(), p.light_in_object.y(), p.light_in_object.z()}}});
  nlohmann::json all = nlohmann::json::array();
  for (const auto& c : cells) all.push_back(to_json(c));
  const nlohmann::json doc = {{"mesh", o.mesh},
                              {"atlas", o.atlas},
                              {"colour", o.colour},
                              {"held_out", poses},
                              {"seconds", seconds_since(start)},
                              {"cells", all}};
  {
    std::ofstream out(o.out / "bench.json");
    out << doc.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
    if (!out) throw std::runtime_error("cannot write " + (o.out / "bench.json").string());
  }
  write_bench_png((o.out / "bench.png").string(), cells);
  return cells;
}

std::string bench_table(const std::vector<Cell>& cells) {
  struct Row {
    std::vector<const Cell*> seeds;
  };
  std::vector<std::tuple<std::string, planner::Strategy, int>> order;
  std::map<std::tuple<std::string, planner::Strategy, int>, Row> rows;
  for (const auto& c : cells) {
    const auto key = std::make_tuple(c.material, c.strategy, c.views);
    if (!rows.count(key)) order.push_back(key);
    rows[key].seeds.push_back(&c);
  }
  std::ostringstream s;
  char line[400];
  std::snprintf(line, sizeof line, "%-24s %-8s %5s %-24s %7s %9s %7s %6s %6s %7s %7s %8s %5s %6s %7s\n", "material",
                "strategy", "views", "error [seeds]", "floor", "on fitted", "floor", "ratio", "fitted", "rho_d",
                "mirror", "clusters", "lobes", "N", "seconds");
  s << line;
  for (const auto& key : order) {
    const Row& r = rows[key];
    double e = 0, lo = 1e300, hi = -1e300, fl = 0, ef = 0, ff = 0, share = 0, rho = 0, worst = 0, clusters = 0, n = 0,
           lobes = 0, secs = 0;
    int ok = 0, with_rho = 0;
    std::string failed;
    for (const Cell* c : r.seeds) {
      if (!c->failure.empty()) {
        failed = c->failure;
        continue;
      }
      ++ok;
      e += c->error_all;
      lo = std::min(lo, c->error_all);
      hi = std::max(hi, c->error_all);
      fl += c->floor_all;
      ef += c->error_fitted;
      ff += c->floor_fitted;
      share += c->fitted_share;
      if (c->rho_median >= 0) {
        rho += c->rho_median;
        ++with_rho;
      }
      for (const auto& m : c->mirror) worst = std::max(worst, std::abs(m.error));
      clusters += static_cast<double>(c->clusters);
      n += c->lobe_n;
      lobes += static_cast<double>(c->lobes);
      secs += c->scan_seconds();
    }
    // A file's name without its folder and extension: the table's column is narrow.
    const std::string material = fs::path(std::get<0>(key)).extension() == ".toml"
                                     ? fs::path(std::get<0>(key)).stem().string()
                                     : std::get<0>(key);
    if (ok == 0) {
      std::snprintf(line, sizeof line, "%-24.24s %-8s %5d failed: %s\n", material.c_str(),
                    std::string(base::enum_name(std::get<1>(key))).c_str(), std::get<2>(key), failed.c_str());
      s << line;
      continue;
    }
    char spread[40];
    std::snprintf(spread, sizeof spread, "%.4f [%.4f-%.4f]", e / ok, lo, hi);
    char rho_text[16] = "-", ratio_text[16] = "-";
    if (ff / ok > 1e-4) std::snprintf(ratio_text, sizeof ratio_text, "%.2f", ef / ff);
    if (with_rho) std::snprintf(rho_text, sizeof rho_text, "%.2f%%", 100 * rho / with_rho);
    std::snprintf(line, sizeof line,
                  "%-24.24s %-8s %5d %-24s %7.4f %9.4f %7.4f %6s %5.0f%% %7s %6.1f%% %8.1f %5.1f %6.1f %7.0f\n",
                  material.c_str(), std::string(base::enum_name(std::get<1>(key))).c_str(), std::get<2>(key), spread,
                  fl / ok, ef / ok, ff / ok, ratio_text, 100 * share / ok, rho_text, 100 * worst, clusters / ok,
                  lobes / ok, n / ok, secs / ok);
    s << line;
  }
  return s.str();
}

}  // namespace gonio::bench
