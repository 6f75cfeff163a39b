#include "commands.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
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

// Runs `parse` on an option's text; its refusal names the option.
template <class Parse>
auto option(const std::string& flag, Parse parse, const std::string& text) {
  try {
    return parse(text);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(flag + " " + e.what());
  }
}

gp::UncertaintyOptions uncertainty_options(const std::string& norm, const std::string& continuation) {
  gp::UncertaintyOptions u;
  u.norm = option("--norm", base::parse_enum<gp::CovarianceNorm>, norm);
  u.continuation = option("--continuation", base::parse_enum<gp::RankContinuation>, continuation);
  return u;
}

std::vector<double> parse_beta(const std::string& text, const gp::BrdfModel& model) {
  const auto beta = parse_numbers(text, "--beta");
  if (auto why = model.check(beta); !why.empty()) throw std::invalid_argument("--beta: " + why);
  return beta;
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

// The planning options of `plan` and `replay`; a problem names its command-line flag.
daemon::PlanningOptions planning_options(const ObjectCommand& c) {
  daemon::PlanningOptions o;
  o.atlas = c.atlas;
  o.uv = option("--uv", base::parse_enum<geometry::UvSource>, c.uv);
  o.norm = option("--norm", base::parse_enum<gp::CovarianceNorm>, c.norm);
  o.continuation = option("--continuation", base::parse_enum<gp::RankContinuation>, c.continuation);
  o.objective = option("--objective", base::parse_enum<gp::Objective>, c.objective);
  o.beta = parse_numbers(c.beta, "--beta");
  o.distance = c.distance;
  o.fov = c.fov_degrees * kDegree;
  o.min_separation = c.min_separation_degrees * kDegree;
  o.min_elevation = c.min_elevation_degrees * kDegree;
  o.max_elevation = c.max_elevation_degrees * kDegree;
  o.threads = c.threads;
  o.evaluator = c.evaluator;
  return o;
}

void check(const daemon::PlanningOptions& o) {
  if (auto p = o.validate()) {
    std::string flag = p->key;
    std::replace(flag.begin(), flag.end(), '_', '-');
    throw std::invalid_argument("--" + flag + " " + p->message);
  }
}

std::unique_ptr<daemon::PlanningSession> open_object(const ObjectCommand& c, daemon::PlanningOptions o) {
  if (c.mesh.empty()) throw std::invalid_argument("--mesh is required");
  geometry::ObjectSpec spec{c.mesh, c.units, c.up, 0.0, c.radius_mm / 1000.0};
  if (auto p = spec.validate())
    throw std::invalid_argument("--" + (p->first == "radius_mm" ? "radius-mm" : p->first) + " " + p->second);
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
  std::cout << "gonio " << what << ": " << c.mesh << " (" << s.object().mesh.triangles.size() << " triangles), atlas "
            << c.atlas << "x" << c.atlas << " from " << s.object().atlas.source << ", "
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
    j["mesh"] = c.mesh;
    j["atlas"] = {{"resolution", c.atlas},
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
  daemon::PlanningOptions o = planning_options(c);
  o.views = c.views;
  o.strategy = c.strategy;
  o.seed = c.seed;
  o.sphere_points = c.sphere_points;
  o.refine = option("--refine", base::parse_enum<gp::Refinement>, c.refine);
  o.refine_evaluations = c.refine_evaluations;
  o.stop_gain = c.stop_gain;
  if (o.strategy == "views") throw std::invalid_argument("--strategy views is gonio replay");
  const auto s = open_object(c, o);
  auto strategy = s->make_strategy();
  print_header(c, *s, "plan (" + c.strategy + ")");
  std::size_t index = 0;
  const auto records =
      gp::plan_views(s->evaluator(), *strategy, c.views, [&](const gp::ViewRecord& r) { print_row(++index, r); });
  if (records.size() < static_cast<std::size_t>(c.views))
    std::cout << "stopped after " << records.size() << " views: no view gains more than " << c.stop_gain << "\n";
  finish_object(c, *s, records, {{"strategy", c.strategy}, {"seed", c.seed}});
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
  const auto beta = parse_beta(c.material, model);
  const std::string ext = c.out.size() > 4 ? c.out.substr(c.out.size() - 4) : "";
  if (ext != ".png" && ext != ".exr") throw std::invalid_argument("--out must name a .png or .exr file");
  if (!(camera_at.norm() > 1.0)) throw std::invalid_argument("--camera must lie outside the bounding sphere (|p| > 1)");

  geometry::AtlasOptions atlas_options;
  atlas_options.resolution = c.atlas;
  atlas_options.uv = option("--uv", base::parse_enum<geometry::UvSource>, c.uv);
  geometry::Mesh mesh = geometry::load_mesh_or_builtin(c.mesh);
  geometry::normalise_to_unit_sphere(mesh);
  const geometry::SurfaceAtlas atlas = geometry::build_atlas(mesh, atlas_options);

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
  const auto s = open_object(c, planning_options(c));
  print_header(c, *s, "replay of " + c.views_file);
  std::size_t index = 0;
  const auto records = gp::replay_views(s->evaluator(), views, [&](const gp::ViewRecord& r) { print_row(++index, r); });
  finish_object(c, *s, records, {{"views_file", c.views_file}});
  return 0;
}

int run_pixel(const PixelCommand& c) {
  auto model = std::make_shared<gp::LafortuneModel>();
  const auto beta = parse_beta(c.beta, *model);
  gp::EvaluatorOptions eo;
  eo.uncertainty = uncertainty_options(c.norm, c.continuation);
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
    if (c.views <= 0) throw std::invalid_argument("--views must be a positive number of views");
    gp::SearchOptions so;
    so.distance = 2.0;  // any: the one point sits at the origin
    so.sphere_points = c.sphere_points;
    so.refinement = option("--refine", base::parse_enum<gp::Refinement>, c.refine);
    so.refine_evaluations = c.refine_evaluations;
    so.views = c.views;
    so.seed = c.seed;
    auto reach = std::make_shared<gp::ElevationLimits>(0.0, std::numbers::pi / 2, eo.min_separation);
    auto strategy = gp::make_strategy("planner", so, reach);
    records = gp::plan_views(*evaluator, *strategy, c.views);
  }

  // Replay state step by step to report the covariance after each view.
  auto replay = gp::make_cpu_evaluator(gp::one_pixel_surface(model, beta), eo);
  json out = {{"beta", beta}, {"views", json::array()}};
  std::cout
      << "gonio pixel: beta = " << c.beta << "\n"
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
  gonio::daemon::ReconstructionOptions o;
  o.atlas = c.atlas;
  o.fit.max_clusters = c.max_clusters;
  gonio::daemon::Reconstruction r(gonio::daemon::ScanSpec::load(dir / "scan.toml"), dir, o);
  const int added = r.add_views();
  const auto& fit = r.refit();
  std::printf("%zu views (%d resampled now), %zu of %zu texels fitted, %zu clusters, rms normalised residual %.3f\n",
              r.sampled_views().size(), added, fit.fitted(), fit.texels(), fit.clusters.size(), fit.rms);
  for (const auto& k : fit.clusters)
    std::printf("  cluster: %zu texels, rho_d %.4f, c_xy %.4f, c_z %.4f, N %.1f\n", k.texels, k.diffuse[0], k.lobe.c_xy,
                k.lobe.c_z, k.lobe.n);
  std::printf("wrote %s/{svbrdf.exr, diffuse.png, object.obj, object.mtl, uncertainty.png, rank.png, report.json}\n",
              r.fit_dir().c_str());
  return 0;
}

}  // namespace gonio::cli
