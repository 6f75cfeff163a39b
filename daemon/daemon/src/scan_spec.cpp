#include "gonio/daemon/scan_spec.h"

#include <algorithm>

#include <fstream>
#include <numbers>
#include <sstream>

#include "gonio/base/config_table.h"
#include "gonio/geometry/mesh.h"

namespace gonio::daemon {

namespace {
constexpr double kDeg = std::numbers::pi / 180.0;
using base::ConfigError;
using base::config::Table;

Eigen::Vector3d direction(Table& t, const std::string& key) {
  const toml::node* n = t.find(key);
  const auto v = t.numbers(key, {}, -1e6, 1e6);
  if (v.size() != 3) t.fail(n, key, n ? "takes [x, y, z]" : "missing");
  const Eigen::Vector3d d(v[0], v[1], v[2]);
  if (!(d.norm() > 0)) t.fail(n, key, "must not be zero");
  return d.normalized();
}
}  // namespace

ScanSpec ScanSpec::parse(const std::string& text, const std::string& file, const std::filesystem::path& base) {
  toml::table root = base::config::parse(text, file);  // the mesh path may be resolved in it
  ScanSpec s;
  s.text = text;
  bool resolved = false;  // a relative mesh path made absolute
  Table top(root, "", file);
  s.name = top.text("name", "");
  {
    Table t = top.subtable("object");
    const toml::node* mesh = t.find("mesh");
    s.object.mesh = t.text("mesh", "", true);
    if (!geometry::is_builtin_mesh(s.object.mesh) && std::filesystem::path(s.object.mesh).is_relative() &&
        !base.empty()) {
      // The spec as accepted names the mesh as found, wherever it is read again.
      s.object.mesh = std::filesystem::absolute(base / s.object.mesh).lexically_normal().string();
      root["object"].as_table()->insert_or_assign("mesh", s.object.mesh);
      resolved = true;
    }
    s.object.units = t.choice("units", s.object.units);
    s.object.up = t.choice("up", s.object.up);
    s.object.turn = t.number("turn_deg", 0, -360, 360) * kDeg;
    s.object.radius = t.number("radius_mm", 0, 0, 1e4) / 1000.0;
    const auto offset = t.triple("offset_mm", {0, 0, 0}, -1e4, 1e4);
    s.object.offset = Eigen::Vector3d(offset[0], offset[1], offset[2]) / 1000.0;
    if (auto p = s.object.validate()) t.fail(p->key == "mesh" ? mesh : t.find(p->key), p->key, p->message);
    t.no_unknown_keys();
  }
  {
    Table t = top.subtable("planner");
    PlanningOptions& o = s.planner;
    o.strategy = t.choice("strategy", o.strategy);
    o.seed = static_cast<std::uint64_t>(t.number("seed", 1, 0, 9.007199254740992e15));
    o.atlas = t.integer("atlas", o.atlas, 8, 4096);
    o.uv = t.choice("uv", o.uv);
    o.norm = t.choice("norm", o.norm);
    o.continuation = t.choice("continuation", o.continuation);
    o.objective = t.choice("objective", o.objective);
    o.beta = t.numbers("beta", o.beta, -1e6, 1e6);
    o.min_separation = t.number("min_separation_deg", 5, 0, 179) * kDeg;
    o.evaluator = t.choice("evaluator", o.evaluator);
    o.threads = t.integer("threads", 0, 0, 1024);
    o.sphere_points = t.integer("sphere_points", o.sphere_points, 4, 2000);
    o.refine = t.choice("refine", o.refine);
    o.refine_evaluations = t.integer("refine_evaluations", o.refine_evaluations, 0, 100000);
    o.stop_gain = t.number("stop_gain", 0, -1e300, 1e300);
    o.motion_cost = t.flag("motion_cost", o.motion_cost);
    s.feedback = t.flag("feedback", s.feedback);
    if (auto p = o.validate(); p && p->key != "views") {
      const std::string key = p->key == "min_separation" ? "min_separation_deg" : p->key;
      t.fail(t.find(key), key, p->message);
    }
    t.no_unknown_keys();
  }
  {
    Table t = top.subtable("budget");
    s.budget.views = t.integer("views", s.budget.views, 1, 10000);
    s.budget.time = t.number("time_s", 0, 0, 1e7);
    s.budget.full_rank_fraction = t.number("full_rank_fraction", 0, 0, 1);
    if (t.find("p90_log10_u")) s.budget.p90_log10_u = t.number("p90_log10_u", 0, -300, 300);
    t.no_unknown_keys();
  }
  s.planner.views = s.budget.views;
  {
    Table t = top.subtable("capture");
    s.capture.exposure = t.number("exposure_ms", 0, 0, 1e6) / 1000.0;
    s.capture.frames = t.integer("hdr_frames", s.capture.frames, 1, 15);
    s.capture.step = t.number("hdr_step", s.capture.step, 1.001, 16);
    s.capture.extend =
        t.integer("hdr_extend", std::min(s.capture.extend, 15 - s.capture.frames), 0, 15 - s.capture.frames);
    s.capture.dark_frames = t.flag("dark_frames", s.capture.dark_frames);
    t.no_unknown_keys();
  }
  if (const toml::node* n = top.find("view")) {
    if (!n->is_array_of_tables()) top.fail(n, "view", "must be an array of tables ([[view]])");
    int k = 0;
    for (const auto& e : *n->as_array()) {
      Table t(*e.as_table(), "view[" + std::to_string(++k) + "]", file);
      const Eigen::Vector3d camera = direction(t, "camera"), light = direction(t, "light");
      s.views.push_back({camera, light});
      t.no_unknown_keys();
    }
    if (s.planner.strategy != planner::Strategy::views)
      top.fail(n, "view", "given views need strategy = \"views\" in [planner]");
  }
  if (s.planner.strategy == planner::Strategy::views) {
    if (s.views.empty()) top.fail(nullptr, "view", "strategy \"views\" needs [[view]] entries");
    if (static_cast<int>(s.views.size()) < s.budget.views)
      s.budget.views = s.planner.views = static_cast<int>(s.views.size());
  }
  top.no_unknown_keys();
  if (resolved) {
    std::ostringstream out;
    out << root << "\n";
    s.text = out.str();
  }
  return s;
}

ScanSpec ScanSpec::load(const std::filesystem::path& path) {
  return parse(base::config::read_file(path, "scan file"), path.string(), path.parent_path());
}

}  // namespace gonio::daemon
