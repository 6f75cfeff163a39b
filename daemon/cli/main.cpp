// gonio: plan and judge reflectance scans offline.
#include <cmath>
#include <exception>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <numbers>

#include "bench_command.h"
#include "commands.h"

namespace {

namespace gb = gonio::base;
constexpr double kDegree = std::numbers::pi / 180.0;

// The flags write the options themselves: an option's default is the one its struct gives, and a
// refusal names the flag.
[[noreturn]] void refuse(const std::string& flag, const std::exception& e) {
  throw CLI::ValidationError(flag + " " + e.what());
}

template <class E>
CLI::Option* add_choice(CLI::App* app, const std::string& flag, E& value, const std::string& help) {
  return app
      ->add_option_function<std::string>(
          flag,
          [&value, flag](const std::string& name) {
            try {
              value = gb::parse_enum<E>(name);
            } catch (const std::invalid_argument& e) {
              refuse(flag, e);
            }
          },
          help)
      ->default_str(std::string(gb::enum_name(value)));
}

// An angle given in degrees into radians.
CLI::Option* add_degrees(CLI::App* app, const std::string& flag, double& radians, const std::string& help) {
  return app
      ->add_option_function<double>(
          flag, [&radians](double degrees) { radians = degrees * kDegree; }, help)
      ->default_str(CLI::detail::to_string(std::round(radians / kDegree * 1e9) / 1e9));
}

// Numbers given as "a,b,c", read strictly.
CLI::Option* add_numbers(CLI::App* app, const std::string& flag, std::vector<double>& numbers,
                         const std::string& help) {
  std::string shown;
  for (double x : numbers) shown += (shown.empty() ? "" : ",") + CLI::detail::to_string(x);
  return app
      ->add_option_function<std::string>(
          flag,
          [&numbers, flag](const std::string& text) {
            try {
              numbers = gb::parse_numbers(text, flag);
            } catch (const std::invalid_argument& e) {
              throw CLI::ValidationError(e.what());
            }
          },
          help)
      ->default_str(shown);
}

void add_object_options(CLI::App* app, gonio::cli::ObjectCommand& c) {
  gonio::geometry::ObjectSpec& s = c.object;
  gonio::daemon::PlanningOptions& o = c.planning;
  app->add_option("--mesh", s.mesh, "object mesh (OBJ, PLY, OFF, STL) or built-in 'sphere' / 'torus'")->required();
  add_choice(app, "--units", s.units, "the mesh file's length unit: mm, cm, m or in");
  add_choice(app, "--up", s.up, "the mesh file's up axis: z or y (OBJ, glTF)");
  app->add_option_function<double>(
      "--radius-mm", [&s](double mm) { s.radius = mm / 1000.0; },
      "the object's bounding-sphere radius (default: from the mesh and --units)");
  app->add_option("--atlas", o.atlas, "atlas resolution (texels per side)")->capture_default_str();
  add_choice(app, "--uv", o.uv, "atlas layout: auto, mesh (its UVs) or generated");
  add_choice(app, "--norm", o.norm, "covariance norm: 2 or frob");
  add_choice(app, "--continuation", o.continuation, "below full rank: exponential or linear");
  add_choice(app, "--objective", o.objective, "spatially-varying or homogeneous");
  add_numbers(app, "--beta", o.beta, "Lafortune parameters rho_d,c_xy,c_z,N of every point");
  app->add_option("--distance", o.distance, "camera and light distance in bounding-sphere radii")
      ->capture_default_str();
  add_degrees(app, "--fov", o.fov, "camera field of view in degrees (0: frames the object)");
  add_degrees(app, "--min-separation", o.min_separation, "least camera-light angle, degrees");
  add_degrees(app, "--min-elevation", o.min_elevation, "lowest reachable elevation, degrees");
  add_degrees(app, "--max-elevation", o.max_elevation, "highest reachable elevation, degrees");
  app->add_option("--threads", o.threads, "worker threads of the CPU evaluator (0: all cores)")->capture_default_str();
  add_choice(app, "--evaluator", o.evaluator, "cpu, gpu or auto (a graphics card if there is one)");
  app->add_option("--rig", c.rig, "rig configuration: plan only what its gantry can reach, at its distance");
  app->add_option("--json", c.json_path, "write the per-view results as JSON");
  app->add_option("--uncertainty-png", c.png_path, "write the atlas coloured by log ||CoV||");
}

void add_search_options(CLI::App* app, gonio::daemon::PlanningOptions& o) {
  app->add_option("--seed", o.seed, "seed of every random choice")->capture_default_str();
  app->add_option("--sphere-points", o.sphere_points, "positions of the discrete search")->capture_default_str();
  add_choice(app, "--refine", o.refine, "local refinement: nelder-mead, powell or none");
  app->add_option("--refine-evaluations", o.refine_evaluations, "candidates the refinement may evaluate")
      ->capture_default_str();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"gonio: plan reflectance scans that minimise BRDF uncertainty"};
  app.require_subcommand(1);

  gonio::cli::PlanCommand plan;
  auto* plan_cmd = app.add_subcommand("plan", "plan views of an object and report each one");
  add_object_options(plan_cmd, plan);
  add_search_options(plan_cmd, plan.planning);
  plan_cmd->add_option("--views", plan.planning.views, "views to plan")->capture_default_str();
  add_choice(plan_cmd, "--strategy", plan.planning.strategy, "planner, random, uniform or front");
  plan_cmd->add_option("--stop-gain", plan.planning.stop_gain, "stop once no view gains more")->capture_default_str();

  gonio::cli::ReplayCommand replay;
  auto* replay_cmd = app.add_subcommand("replay", "measure a given list of views the same way");
  add_object_options(replay_cmd, replay);
  replay_cmd->add_option("--views-file", replay.views_file, "JSON {\"views\":[{\"camera\":[x,y,z],\"light\":[x,y,z]}]}")
      ->required();

  gonio::cli::PixelCommand pixel;
  auto* pixel_cmd = app.add_subcommand("pixel", "the one-pixel object of the paper's section 5");
  add_search_options(pixel_cmd, pixel.planning);
  pixel_cmd->add_option("--views", pixel.planning.views, "views to plan")->capture_default_str();
  add_numbers(pixel_cmd, "--beta", pixel.planning.beta, "Lafortune parameters rho_d,c_xy,c_z,N");
  pixel_cmd->add_option("--replay", pixel.replay_path, "JSON {\"views\":[{\"wi\":[x,y,z],\"wo\":[x,y,z]}]}");
  add_choice(pixel_cmd, "--norm", pixel.planning.norm, "covariance norm: 2 or frob");
  add_choice(pixel_cmd, "--continuation", pixel.planning.continuation, "below full rank: exponential or linear");
  pixel_cmd->add_option("--json", pixel.json_path, "write the per-view results as JSON");

  gonio::cli::RenderCommand render;
  auto* render_cmd = app.add_subcommand("render", "render the object as a camera sees it under a point light");
  render_cmd->add_option("--mesh", render.mesh, "object mesh or built-in 'sphere' / 'torus'")->required();
  render_cmd
      ->add_option("--camera", render.camera, "camera position x,y,z (bounding-sphere radii), looking at the centre")
      ->required();
  render_cmd->add_option("--light", render.light, "point light position x,y,z (bounding-sphere radii)")->required();
  add_numbers(render_cmd, "--material", render.material, "Lafortune parameters rho_d,c_xy,c_z,N of the whole object");
  render_cmd->add_option("--intensity", render.intensity, "light intensity, W/sr")->capture_default_str();
  render_cmd->add_option("--width", render.width, "image width, pixels")->capture_default_str();
  render_cmd->add_option("--height", render.height, "image height, pixels")->capture_default_str();
  render_cmd->add_option("--fov", render.fov_degrees, "horizontal field of view, degrees (default: frames the object)");
  render_cmd->add_option("--intrinsics", render.intrinsics, "fx,fy,cx,cy in pixels (instead of --fov)");
  render_cmd->add_option("--atlas", render.atlas.resolution, "resolution of the parameter atlas")
      ->capture_default_str();
  add_choice(render_cmd, "--uv", render.atlas.uv, "atlas layout: auto, mesh or generated");
  render_cmd->add_option("--out", render.out, "F.png (16-bit linear, plus F.object.png, F.shadow.png) or F.exr")
      ->required();

  gonio::cli::FitCommand fit;
  auto* fit_cmd = app.add_subcommand(
      "fit", "fit the SVBRDF of a journalled scan (STATE_DIR/scans/ID); exit 0 fitted, 3 nothing to do, 1 failed");
  fit_cmd->add_option("scan_dir", fit.scan_dir, "the scan's folder")->required();
  fit_cmd->add_option("--atlas", fit.options.atlas, "reconstruction atlas, texels per side")->capture_default_str();
  fit_cmd->add_option("--max-clusters", fit.options.fit.max_clusters, "materials the fit may tell apart")
      ->capture_default_str();

  gonio::cli::BenchCommand bench;
  bench.options.rig_file = GONIO_DEFAULT_SIM_RIG;
  auto* bench_cmd = app.add_subcommand(
      "bench", "simulated scans of materials, fitted and re-rendered at held-out views against the truth");
  bench_cmd->add_option("--mesh", bench.options.mesh, "sphere, torus or a mesh file")->capture_default_str();
  add_choice(bench_cmd, "--up", bench.options.up, "the mesh file's up axis: z or y");
  bench_cmd
      ->add_option("--material", bench.options.materials,
                   "a bundled name, rho_d,c_xy,c_z,N, or a TOML file holding a material table (repeatable)")
      ->required();
  bench_cmd->add_option("--strategy", bench.strategies, "planner, uniform, random, front (comma-separated)")
      ->capture_default_str();
  bench_cmd->add_option("--views", bench.views, "view counts (comma-separated)")->capture_default_str();
  bench_cmd->add_option("--seeds", bench.seeds, "scan seeds (comma-separated)")->capture_default_str();
  bench_cmd->add_option("--held-out", bench.options.held_out, "held-out (camera, light) pairs")->capture_default_str();
  bench_cmd->add_option("--atlas", bench.options.atlas, "reconstruction atlas, texels per side")->capture_default_str();
  bench_cmd->add_option("--jobs", bench.options.jobs, "cells at once")->capture_default_str();
  bench_cmd->add_option("--time-scale", bench.options.time_scale, "the simulated rig's seconds per second")
      ->capture_default_str();
  bench_cmd->add_flag("--keep", bench.options.keep_scans, "keep each cell's scan and fit under OUT/cells/");
  bench_cmd->add_flag("--colour", bench.options.colour,
                      "an RGB16 camera in place of the rig file's: coloured truths fitted per channel");
  bench_cmd->add_option("--rig", bench.options.rig_file, "the simulated rig's file")->capture_default_str();
  bench_cmd->add_option("--out", bench.options.out, "the folder for bench.json and bench.png")->required();

  gonio::cli::RigCommand rig;
  auto* rig_cmd = app.add_subcommand("rig", "bring-up and manual control of the gantry");
  rig_cmd->add_option("--config", rig.config, "rig configuration (TOML)")->capture_default_str();
  rig_cmd->add_option("--port", rig.port, "Modbus TCP port, overriding the configuration's");
  rig_cmd->require_subcommand(1);
  rig_cmd->add_subcommand("status", "each axis's state and position, and the pose")->callback([&] {
    rig.action = "status";
  });
  rig_cmd->add_subcommand("home", "home every axis")->callback([&] { rig.action = "home"; });
  auto* move = rig_cmd->add_subcommand("move", "move camera and light along directions from the object's centre");
  move->add_option("--camera", rig.camera, "camera direction x,y,z")->required();
  move->add_option("--light", rig.light, "light direction x,y,z")->required();
  move->callback([&] { rig.action = "move"; });
  auto* jog = rig_cmd->add_subcommand("jog", "move one axis by DELTA degrees");
  jog->add_option("axis", rig.axis, "axis name")->required();
  auto* delta = jog->add_option("delta", rig.delta, "degrees, a decimal number");
  // CLI11 takes "-inf" or "-.5" for options, not for DELTA: such a word reaches the jog as an
  // extra and becomes DELTA, so that gonio says what is wrong with it (or moves by -0.5).
  jog->allow_extras();
  jog->callback([&rig, jog, delta] {
    rig.action = "jog";
    std::vector<std::string> extras = jog->remaining();
    std::erase(extras, "--");  // "jog turntable -- -inf" as much as "jog turntable -inf"
    if (delta->count() == 0 && !extras.empty()) {
      rig.delta = extras.front();
      extras.erase(extras.begin());
    } else if (delta->count() == 0) {
      throw CLI::RequiredError("DELTA (the jog's degrees)");
    }
    if (!extras.empty()) throw CLI::ExtrasError(jog->get_name(), extras);
  });
  auto* capture =
      rig_cmd->add_subcommand("capture", "a frame (or --hdr radiance) with the configured camera and light");
  capture->add_option("--out", rig.out, "F.png (raw frame) or, with --hdr, F.exr; metadata in F.json")->required();
  capture->add_flag("--hdr", rig.hdr, "a bracket of 5 exposures merged to radiance, dark frames subtracted");
  capture->add_flag("--dark", rig.dark, "with the light off");
  capture->add_option("--exposure-ms", rig.exposure_ms, "exposure (default: the configuration's)");
  capture->callback([&] { rig.action = "capture"; });
  auto* response =
      rig_cmd->add_subcommand("response", "recover an 8-bit camera's response curve, for [camera] response");
  response->add_option("--out", rig.out, "F.json")->required();
  response->add_option("--exposure-ms", rig.exposure_ms,
                       "the middle of 7 exposures x1/8 ... x8 (default: the configuration's)");
  response->callback([&] { rig.action = "response"; });
  auto* calibrate = rig_cmd->add_subcommand(
      "calibrate", "the camera's intrinsics from chessboard or ChArUco photographs, for [camera] calibration");
  calibrate->add_option("images", rig.images, "photographs of the board, tilted differently")->required();
  calibrate->add_option("--board", rig.board, "inner corners, COLUMNSxROWS (a ChArUco board: its squares)")
      ->capture_default_str();
  calibrate->add_option("--square-mm", rig.square_mm, "corner spacing")->capture_default_str();
  calibrate->add_option("--marker-mm", rig.marker_mm, "a ChArUco board: its markers' side");
  calibrate->add_option("--dictionary", rig.dictionary, "a ChArUco board: its ArUco dictionary (4x4_50 ... 7x7_1000)")
      ->capture_default_str();
  calibrate->add_flag("--fix-aspect", rig.fix_aspect, "fx = fy");
  calibrate->add_option("--out", rig.out, "the calibration file (JSON)")->required();
  calibrate->callback([&] { rig.action = "calibrate"; });
  auto* placement = rig_cmd->add_subcommand(
      "placement", "where the scan's object stands on the turntable, for its [object] offset_mm and turn_deg");
  placement->add_option("scan", rig.scan, "the scan file (TOML) whose [object] is on the turntable")->required();
  placement->add_option("--views", rig.views, "photographs around the object, the light beside the camera")
      ->capture_default_str();
  placement->add_option("--out", rig.out, "also write the two lines to this file");
  placement->callback([&] { rig.action = "placement"; });
  auto* radiometry = rig_cmd->add_subcommand(
      "radiometry",
      "the camera's counts_per_radiance from a diffuse reference of known albedo, for [camera] calibration");
  radiometry->add_option("scan", rig.scan, "a scan file (TOML) whose [object] is the reference, where it stands")
      ->required();
  radiometry
      ->add_option("--albedo", rig.albedo,
                   "the reference's diffuse reflectance, 0 to 1 (a white standard's certificate)")
      ->required();
  radiometry->add_option("--views", rig.radiometry_views, "photographs around the reference")->capture_default_str();
  radiometry->add_option("--out", rig.out, "the calibration (JSON): the camera's, with counts_per_radiance set")
      ->required();
  radiometry->callback([&] { rig.action = "radiometry"; });
  rig_cmd->add_subcommand("estop", "stop every axis and latch")->callback([&] { rig.action = "estop"; });
  rig_cmd->add_subcommand("clear", "clear faults and the e-stop latch")->callback([&] { rig.action = "clear"; });

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "gonio: error: " << e.what() << " (see gonio --help)\n";
    return e.get_exit_code();
  }
  try {
    if (*plan_cmd) return gonio::cli::run_plan(plan);
    if (*replay_cmd) return gonio::cli::run_replay(replay);
    if (*pixel_cmd) return gonio::cli::run_pixel(pixel);
    if (*render_cmd) return gonio::cli::run_render(render);
    if (*rig_cmd) return gonio::cli::run_rig(rig);
    if (*fit_cmd) return gonio::cli::run_fit(fit);
    if (*bench_cmd) return gonio::cli::run_bench(bench);
  } catch (const std::exception& e) {
    std::cerr << "gonio: error: " << e.what() << "\n";
    return 1;
  }
  return 2;
}
