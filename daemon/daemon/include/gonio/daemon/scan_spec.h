#pragma once
// A scan as a lab asks for it (a TOML file, keys in millimetres and degrees): the object and how
// it stands on the turntable, the planner, the budgets that end the scan, and how each view is
// captured. Every key has a default (config/scan.toml documents them); anything else — an
// unknown key, a wrong type, a value out of range — is refused naming the file, line and key.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "gonio/daemon/planning_session.h"
#include "gonio/planner/evaluator.h"

namespace gonio::daemon {

struct ScanBudget {
  int views = 12;     // planned views in all
  double time = 0.0;  // wall-clock seconds; 0: none
  // Stop once this fraction of the surface points is at full rank (0: no such target).
  double full_rank_fraction = 0.0;
  // Stop once the 90th percentile of log10 U over the points is below this (none: no target).
  std::optional<double> p90_log10_u;
};

struct CaptureSpec {
  double exposure = 0.0;  // seconds, the middle of the HDR bracket; 0: the rig's camera's
  int frames = 5;
  double step = 4.0;
  int extend = 3;  // shorter exposures added while pixels saturate (HdrSettings::extend)
  bool dark_frames = true;
};

struct ScanSpec {
  std::string name;
  geometry::ObjectSpec object;
  PlanningOptions planner;  // planner.views is budget.views
  // Each next view planned for the material measured so far: before view k, the SVBRDF fitted
  // to views 0..k-2 (on the planning atlas) replaces planner.beta. Needs calibrated views.
  bool feedback = true;
  std::vector<planner::View> views;  // strategy "views": directions from the centre
  ScanBudget budget;
  CaptureSpec capture;
  std::string text;  // the file as accepted

  // Throws base::ConfigError ("file:line: key: what is wrong"). A relative mesh path is
  // taken from `base` (the spec file's folder).
  static ScanSpec parse(const std::string& text, const std::string& source_name,
                        const std::filesystem::path& base = {});
  static ScanSpec load(const std::filesystem::path& path);
};

}  // namespace gonio::daemon
