#include "commands.h"

#include <signal.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <iostream>
#include <iterator>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <thread>

#include <nlohmann/json.hpp>

#include "gonio/base/input.h"
#include "gonio/daemon/planning_session.h"
#include "gonio/daemon/reconstruction.h"
#include "gonio/fit/image_files.h"
#include "gonio/fit/uncertainty_png.h"
#include "gonio/gpu/gpu_evaluator.h"
#include "gonio/gpu/renderer.h"
#include "gonio/planner/brdf.h"
#include "gonio/planner/plan.h"
#include "gonio/planner/search.h"
#include "gonio/rig/rig_reachability.h"

namespace gonio::cli {

namespace {

using base::read_json_file;
using base::read_vec;
using base::read_views_file;
using base::write_json_file;
using nlohmann::json;
namespace gp = gonio::planner;
constexpr double kDegree = std::numbers::pi / 180.0;

// "0.3,-0.8,0.8,10": numbers as a person types them.
std::string joined(const std::vector<double>& v) {
  std::string s;
  for (double x : v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", x);
    if (!s.empty()) s += ',';
    s += buf;
  }
  return s;
}

std::string sci(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.3e", v);
  return buf;
}
std::string triple(const Eigen::Vector3d& v) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "(%6.2f %6.2f %6.2f)", v.x(), v.y(), v.z());
  return buf;
}

void check(const daemon::PlanningOptions& o) {
  if (auto p = o.validate()) {
    std::string flag = p->key;
    std::replace(flag.begin(), flag.end(), '_', '-');
    throw std::invalid_argument("--" + flag + " " + p->message);
  }
}

std::unique_ptr<daemon::PlanningSession> open_object(const ObjectCommand& c, daemon::PlanningOptions o) {
  const geometry::ObjectSpec& spec = c.object;
  if (spec.mesh.empty()) throw std::invalid_argument("--mesh is required");
  if (auto p = spec.validate())
    throw std::invalid_argument("--" + (p->key == "radius_mm" ? "radius-mm" : p->key) + " " + p->message);
  check(o);
  geometry::LoadedObject object = geometry::load_object(spec);
  std::shared_ptr<const gp::Reachability> reach;
  if (!c.rig.empty()) {
    // The rig decides what is reachable, and how far its camera is in object radii.
    if (object.radius <= 0)
      throw std::invalid_argument("--rig needs the object's size: give --radius-mm for a built-in shape");
    const auto rig = gonio::drivers::RigConfig::load(c.rig);
    reach = std::make_shared<gonio::rig::RigReachability>(rig);
    o.distance = rig.camera_radius / object.radius;
    if (!(o.distance > 1.0))
      throw std::invalid_argument("the object (radius " + std::to_string(object.radius * 1000) +
                                  " mm) does not fit inside the camera arm's reach");
  }
  return std::make_unique<daemon::PlanningSession>(std::move(object.mesh), o, reach);
}

void print_header(const ObjectCommand& c, const daemon::PlanningSession& s, const std::string& what) {
  const int atlas = c.planning.atlas;
  std::cout << "gonio " << what << ": " << c.object.mesh << " (" << s.object().mesh.triangles.size()
            << " triangles), atlas " << atlas << "x" << atlas << " from " << s.object().atlas.source << ", "
            << s.object().atlas.texels.size() << " surface points; evaluator " << s.evaluator_note() << "\n";
  if (const auto note = s.object().mesh.load_note(); !note.empty()) std::cout << "mesh: " << note << "\n";
  std::cout << "view  camera                 light                  gain        "
               "rank 0/1/2/3/4 %               seen %  med log10 U  evals  plan s\n";
}

void print_row(std::size_t index, const gp::ViewRecord& r) {
  std::string ranks;
  for (double f : r.metrics.rank_fraction) {
    char buf[16];
    std::snprintf(buf, sizeof buf, "%5.1f ", 100.0 * f);
    ranks += buf;
  }
  std::printf("%4zu  %s  %s  %10s  %s  %6.2f  %11.3f  %5zu  %6.3f\n", index, triple(r.view.camera).c_str(),
              triple(r.view.light).c_str(), sci(r.gain).c_str(), ranks.c_str(), 100.0 * r.metrics.seen_fraction,
              r.metrics.median_log10_cov, r.evaluations, r.plan_seconds);
  std::fflush(stdout);
}

void finish_object(const ObjectCommand& c, daemon::PlanningSession& s, const std::vector<gp::ViewRecord>& records,
                   json extra) {
  if (!c.json_path.empty()) {
    json j = std::move(extra);
    j["mesh"] = c.object.mesh;
    j["atlas"] = {{"resolution", c.planning.atlas},
                  {"source", s.object().atlas.source},
                  {"surface_points", s.object().atlas.texels.size()}};
    j["evaluator"] = s.evaluator().name();
    j["views"] = json::array();
    for (const auto& r : records) j["views"].push_back(daemon::to_json(r));
    write_json_file(c.json_path, j);
  }
  if (!c.png_path.empty()) fit::write_uncertainty_png(c.png_path, s.object().atlas, s.evaluator().field());
}

}  // namespace

int run_plan(const PlanCommand& c) {
  const daemon::PlanningOptions& o = c.planning;
  if (o.strategy == gp::Strategy::views) throw std::invalid_argument("--strategy views is gonio replay");
  const auto s = open_object(c, o);
  auto strategy = s->make_strategy();
  const std::string name(base::enum_name(o.strategy));
  print_header(c, *s, "plan (" + name + ")");
  std::size_t index = 0;
  const auto records =
      gp::plan_views(s->evaluator(), *strategy, o.views, [&](const gp::ViewRecord& r) { print_row(++index, r); });
  if (records.size() < static_cast<std::size_t>(o.views))
    std::cout << "stopped after " << records.size() << " views: no view gains more than " << o.stop_gain << "\n";
  finish_object(c, *s, records, {{"strategy", name}, {"seed", o.seed}});
  return 0;
}

int run_render(const RenderCommand& c) {
  if (c.mesh.empty()) throw std::invalid_argument("--mesh is required");
  auto point = [](const std::string& text, const std::string& what) {
    const auto v = parse_numbers(text, what);
    if (v.size() != 3) throw std::invalid_argument(what + " takes x,y,z");
    return Eigen::Vector3d(v[0], v[1], v[2]);
  };
  const Eigen::Vector3d camera_at = point(c.camera, "--camera"), light_at = point(c.light, "--light");
  gp::LafortuneModel model;
  const std::vector<double>& beta = c.material;
  if (auto why = model.check(beta); !why.empty()) throw std::invalid_argument("--material: " + why);
  const std::string ext = c.out.size() > 4 ? c.out.substr(c.out.size() - 4) : "";
  if (ext != ".png" && ext != ".exr") throw std::invalid_argument("--out must name a .png or .exr file");
  if (!(camera_at.norm() > 1.0)) throw std::invalid_argument("--camera must lie outside the bounding sphere (|p| > 1)");

  geometry::Mesh mesh = geometry::load_mesh_or_builtin(c.mesh);
  geometry::normalise_to_unit_sphere(mesh);
  const geometry::SurfaceAtlas atlas = geometry::build_atlas(mesh, c.atlas);

  const double framing = 2.0 * std::asin(1.0 / camera_at.norm()) * 1.05;
  const double fov = c.fov_degrees > 0 ? c.fov_degrees * kDegree : framing;
  auto camera = gonio::gpu::PinholeCamera::looking_at(camera_at, fov, c.width, c.height);
  if (!c.intrinsics.empty()) {
    const auto k = parse_numbers(c.intrinsics, "--intrinsics");
    if (k.size() != 4) throw std::invalid_argument("--intrinsics takes fx,fy,cx,cy");
    camera.fx = k[0];
    camera.fy = k[1];
    camera.cx = k[2];
    camera.cy = k[3];
  }
  gonio::gpu::Renderer renderer(mesh, atlas);
  renderer.set_uniform_parameters(beta.data());
  const auto img = renderer.render(camera, {light_at, c.intensity});

  const std::size_t n = img.radiance.size();
  const float peak = *std::max_element(img.radiance.begin(), img.radiance.end());
  std::size_t covered = 0, dark = 0;
  for (std::size_t i = 0; i < n; ++i) {
    covered += img.object[i];
    dark += img.shadow[i];
  }
  std::vector<float> object(n), shadow(n);
  for (std::size_t i = 0; i < n; ++i) {
    object[i] = img.object[i];
    shadow[i] = img.shadow[i];
  }
  if (ext == ".exr") {
    fit::write_exr(c.out, img.width, img.height,
                   {{"Y", img.radiance.data()}, {"object", object.data()}, {"shadow", shadow.data()}});
    std::cout << "wrote " << c.out << ": linear radiance (Y, W/(m^2 sr) for the light's intensity) and masks";
  } else {
    // Linear 16-bit, the brightest pixel at full scale; masks beside it as 8-bit images.
    std::vector<std::uint16_t> grey(n);
    for (std::size_t i = 0; i < n; ++i)
      grey[i] = static_cast<std::uint16_t>(std::lround(peak > 0 ? 65535.0 * img.radiance[i] / peak : 0.0));
    fit::write_png(c.out, img.width, img.height, 1, 16, grey.data());
    const std::string stem = c.out.substr(0, c.out.size() - 4);
    std::vector<std::uint8_t> m(n);
    for (std::size_t i = 0; i < n; ++i) m[i] = img.object[i] ? 255 : 0;
    fit::write_png(stem + ".object.png", img.width, img.height, 1, 8, m.data());
    for (std::size_t i = 0; i < n; ++i) m[i] = img.shadow[i] ? 255 : 0;
    fit::write_png(stem + ".shadow.png", img.width, img.height, 1, 8, m.data());
    std::cout << "wrote " << c.out << " (linear, 65535 = " << peak << " W/(m^2 sr)), " << stem << ".object.png, "
              << stem << ".shadow.png";
  }
  std::cout << "; object on " << covered << " of " << n << " pixels, " << dark << " of them unlit\n";
  return 0;
}

int run_replay(const ReplayCommand& c) {
  if (c.views_file.empty()) throw std::invalid_argument("--views-file is required");
  const json input = read_views_file(c.views_file, {"camera", "light"});
  std::vector<gp::View> views;
  for (std::size_t i = 0; i < input.size(); ++i) {
    const std::string where = c.views_file + ": view " + std::to_string(i + 1);
    views.push_back({read_vec(input[i]["camera"], where + " camera"), read_vec(input[i]["light"], where + " light")});
    for (const auto* p : {&views.back().camera, &views.back().light}) {
      if (!(p->norm() > 1.0))
        throw std::invalid_argument(where + ": positions must lie outside the bounding sphere (|p| > 1)");
      if (!std::isfinite(p->norm()))
        throw std::invalid_argument(where + ": a position lies too far away to compute with (|p| overflows a double)");
    }
  }
  const auto s = open_object(c, c.planning);
  print_header(c, *s, "replay of " + c.views_file);
  std::size_t index = 0;
  const auto records = gp::replay_views(s->evaluator(), views, [&](const gp::ViewRecord& r) { print_row(++index, r); });
  finish_object(c, *s, records, {{"views_file", c.views_file}});
  return 0;
}

int run_pixel(const PixelCommand& c) {
  auto model = std::make_shared<gp::LafortuneModel>();
  const daemon::PlanningOptions& o = c.planning;
  const std::vector<double>& beta = o.beta;
  if (auto why = model->check(beta); !why.empty()) throw std::invalid_argument("--beta: " + why);
  gp::EvaluatorOptions eo;
  eo.uncertainty.norm = o.norm;
  eo.uncertainty.continuation = o.continuation;
  eo.threads = 1;
  auto evaluator = gp::make_cpu_evaluator(gp::one_pixel_surface(model, beta), eo);

  std::vector<gp::ViewRecord> records;
  if (!c.replay_path.empty()) {
    const json input = read_views_file(c.replay_path, {"wi", "wo"});
    std::vector<gp::View> views;
    for (std::size_t i = 0; i < input.size(); ++i) {
      const std::string where = c.replay_path + ": view " + std::to_string(i + 1);
      const Eigen::Vector3d wi = unit_direction(read_vec(input[i]["wi"], where + " wi"), where + " wi");
      const Eigen::Vector3d wo = unit_direction(read_vec(input[i]["wo"], where + " wo"), where + " wo");
      views.push_back({2.0 * wo, 2.0 * wi});
    }
    records = gp::replay_views(*evaluator, views);
  } else {
    if (o.views <= 0) throw std::invalid_argument("--views must be a positive number of views");
    gp::SearchOptions so;
    so.distance = 2.0;  // any: the one point sits at the origin
    so.sphere_points = o.sphere_points;
    so.refinement = o.refine;
    so.refine_evaluations = o.refine_evaluations;
    so.views = o.views;
    so.seed = o.seed;
    auto reach = std::make_shared<gp::ElevationLimits>(0.0, std::numbers::pi / 2, eo.min_separation);
    auto strategy = gp::make_strategy(gp::Strategy::planner, so, reach);
    records = gp::plan_views(*evaluator, *strategy, o.views);
  }

  // Replay state step by step to report the covariance after each view.
  auto replay = gp::make_cpu_evaluator(gp::one_pixel_surface(model, beta), eo);
  json out = {{"beta", beta}, {"views", json::array()}};
  std::cout
      << "gonio pixel: beta = " << joined(beta) << "\n"
      << "view  wi (light)              wo (camera)             rank  CoV singular values (ascending)              "
         "||CoV||2    ||CoV||F\n";
  for (std::size_t k = 0; k < records.size(); ++k) {
    replay->commit(records[k].view);
    const auto& f = replay->field();
    std::vector<double> sv(f.parameters());
    f.covariance_singular_values(0, sv.data());
    const Eigen::Vector3d wi = records[k].view.light.normalized(), wo = records[k].view.camera.normalized();
    const double n2 = f.covariance_norm(0, gp::CovarianceNorm::two);
    const double nf = f.covariance_norm(0, gp::CovarianceNorm::frobenius);
    std::string svs;
    for (double v : sv) svs += sci(v) + " ";
    std::printf("%4zu  %s  %s  %4d  %s %10s  %10s\n", k + 1, triple(wi).c_str(), triple(wo).c_str(), f.rank(0),
                svs.c_str(), sci(n2).c_str(), sci(nf).c_str());
    out["views"].push_back({{"wi", daemon::to_json(wi)},
                            {"wo", daemon::to_json(wo)},
                            {"rank", f.rank(0)},
                            {"cov_singular_values", sv},
                            {"norm2", n2},
                            {"normF", nf},
                            {"gain", records[k].gain}});
  }
  if (!c.json_path.empty()) write_json_file(c.json_path, out);
  return 0;
}

int run_fit(const FitCommand& c) {
  const std::filesystem::path dir(c.scan_dir);
  gonio::daemon::Reconstruction r(gonio::daemon::ScanSpec::load(dir / "scan.toml"), dir, c.options);
  const int added = r.add_views();
  // What the results were fitted from: the same views with the same options need no new fit.
  const nlohmann::json current = {
      {"views", r.sampled_views()},
      {"options",
       {{"atlas", c.options.atlas}, {"charts", c.options.charts}, {"max_clusters", c.options.fit.max_clusters}}}};
  const std::filesystem::path stamp = r.fit_dir() / "fitted-from.json";
  if (added == 0 && std::filesystem::exists(r.fit_dir() / "report.json")) {
    std::ifstream in(stamp);
    if (nlohmann::json::parse(in, nullptr, false) == current) {
      std::printf("the fit in %s is current for these %zu views and options: nothing to do\n", r.fit_dir().c_str(),
                  r.sampled_views().size());
      return kFitNothingToDo;
    }
  }
  // Gone before the results change, written after they all have: a fit cut short anywhere
  // between is done again, never taken for current.
  std::filesystem::remove(stamp);
  // What a fit killed while writing left staged (NAME.tmp.PID of a process gone) goes.
  for (const auto& e : std::filesystem::directory_iterator(r.fit_dir())) {
    const std::string name = e.path().filename().string();
    const std::size_t at = name.rfind(".tmp.");
    if (at == std::string::npos) continue;
    const int pid = std::atoi(name.c_str() + at + 5);
    if (pid > 0 && ::kill(pid, 0) != 0 && errno == ESRCH) std::filesystem::remove(e.path());
  }
  const auto& fit = r.refit();
  write_json_file(stamp.string(), current);
  std::printf("%zu views (%d resampled now), %zu of %zu texels fitted, %zu clusters, rms normalised residual %.3f\n",
              r.sampled_views().size(), added, fit.fitted(), fit.texels(), fit.clusters.size(), fit.rms);
  for (const auto& k : fit.clusters)
    std::printf("  cluster: %zu texels, rho_d %.4f, lobes (c_xy, c_z, N) %s\n", k.texels, k.diffuse[0],
                fit::describe(k.lobes).c_str());
  std::printf(
      "wrote %s/{svbrdf.exr, diffuse.png, fitted.png, object.obj, object.mtl, uncertainty.png, rank.png, "
      "report.json}\n",
      r.fit_dir().c_str());
  return 0;
}

}  // namespace gonio::cli
