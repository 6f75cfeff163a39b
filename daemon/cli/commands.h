#pragma once
// The subcommands of `gonio`. Each returns the process exit code; bad input throws
// std::exception with a message that names the problem.

#include <string>
#include <vector>

#include <Eigen/Core>

#include "gonio/base/input.h"
#include "gonio/daemon/planning_session.h"
#include "gonio/daemon/reconstruction.h"
#include "gonio/geometry/atlas.h"
#include "gonio/geometry/object.h"

namespace gonio::cli {

// Options shared by `plan` and `replay`: the flags write the object's spec and the method's
// options themselves, whose defaults are theirs.
struct ObjectCommand {
  geometry::ObjectSpec object;  // --mesh, --units, --up, --radius-mm
  daemon::PlanningOptions planning;
  std::string rig;  // a rig configuration: plan only views its gantry can take
  std::string json_path;
  std::string png_path;
};

struct PlanCommand : ObjectCommand {};

struct ReplayCommand : ObjectCommand {
  std::string views_file;
};

// The one-pixel object: the search's options of `plan`, eight views by default as in the paper.
struct PixelCommand {
  PixelCommand() { planning.views = 8; }
  daemon::PlanningOptions planning;
  std::string replay_path;
  std::string json_path;
};

// Refits a journalled scan (a state dir's scans/<id>/) at any atlas resolution.
struct FitCommand {
  std::string scan_dir;
  daemon::ReconstructionOptions options;  // --atlas, --max-clusters
};
// Exit codes: 0 fitted and written; kFitNothingToDo where the results are current for the
// scan's views and these options (nothing written); 1 (main's) where it failed. The results are
// renamed into place together once all are written: a run killed midway leaves the last fit.
constexpr int kFitNothingToDo = 3;
int run_fit(const FitCommand& c);

struct RenderCommand {
  std::string mesh;
  std::string camera, light;                                                   // x,y,z in bounding-sphere radii
  std::vector<double> material{planner::kPaperBeta, planner::kPaperBeta + 4};  // rho_d, c_xy, c_z, N
  double intensity = 10.0;
  int width = 512, height = 512;
  double fov_degrees = 0.0;  // 0: frame the bounding sphere
  std::string intrinsics;    // fx,fy,cx,cy in pixels (overrides --fov)
  geometry::AtlasOptions atlas{.resolution = 256};
  std::string out;
};

// gonio rig --config F ACTION: status, home, move (camera and light directions from the
// object's centre), jog (an axis by degrees), estop, clear. Exit code 1 on any fault.
struct RigCommand {
  std::string config = "config/sim.toml";
  int port = 0;  // overrides the configuration's
  std::string action;
  std::string camera, light;
  std::string axis;
  std::string delta;  // the jog's degrees, as given (parsed strictly by parse_number)
  std::string out;    // capture
  bool hdr = false, dark = false;
  double exposure_ms = 0.0;
  // calibrate: chessboard or ChArUco photographs (taken with `rig capture` at poses that tilt the board)
  std::vector<std::string> images;
  std::string board = "9x6";  // inner corners, columns x rows (ChArUco: squares)
  double square_mm = 25.0;
  double marker_mm = 0.0;  // > 0: a ChArUco board with markers of this side
  std::string dictionary = "4x4_50";
  bool fix_aspect = false;
  // placement: the scan whose [object] is measured, and how many views
  std::string scan;
  int views = 8;
  int radiometry_views = 6;
  double albedo = 0.0;  // radiometry: the reference's
};

int run_plan(const PlanCommand& c);
int run_rig(const RigCommand& c);
int run_render(const RenderCommand& c);
int run_replay(const ReplayCommand& c);
int run_pixel(const PixelCommand& c);

// The strict number readers (parse_number, parse_numbers, unit_direction) are gonio::base's.
using base::parse_number;
using base::parse_numbers;
using base::unit_direction;

}  // namespace gonio::cli
