#include "gonio/sim/sim_config.h"

#include <filesystem>
#include <numbers>
#include <sstream>
#include <system_error>

#include "gonio/base/config_table.h"
#include "gonio/geometry/mesh.h"
#include "gonio/sim/material_config.h"

namespace gonio::sim {

namespace {
constexpr double kDeg = std::numbers::pi / 180.0;
using base::config::Table;
}  // namespace

SimConfig SimConfig::parse(const std::string& text, const std::string& file) {
  const toml::table root = base::config::parse(text, file);
  SimConfig c;
  // The simulated lamp is as bright as the rig's [light] says it is, unless [sim] says otherwise.
  if (const toml::node* light = root.get("light"); light && light->is_table())
    if (auto i = light->as_table()->get("intensity_w_sr"); i && i->is_number() && i->value<double>().value_or(0) > 0)
      c.lamp_intensity = *i->value<double>();
  Table top(root, "", file);
  if (!top.has("sim")) return c;
  Table t = top.subtable("sim");
  c.time_scale = t.number("time_scale", 1.0, 1e-3, 1e4);
  c.camera_fov = t.number("camera_fov_deg", 30, 0.1, 170) * kDeg;
  c.lamp_intensity = t.number("lamp_intensity_w_sr", c.lamp_intensity, 0, 1e6);
  c.following_error = t.number("following_error_deg", 2, 1e-3, 360) * kDeg;
  if (t.has("scene")) {
    Table s = t.subtable("scene");
    c.scene.mesh = s.text("mesh", c.scene.mesh);
    if (!geometry::is_builtin_mesh(c.scene.mesh)) {
      // A file, relative to the rig file (as [camera] response): refused now, not at capture.
      const std::filesystem::path p(c.scene.mesh);
      const std::filesystem::path resolved = p.is_absolute() ? p : std::filesystem::path(file).parent_path() / p;
      std::error_code ec;
      if (!std::filesystem::is_regular_file(resolved, ec))
        s.fail(s.find("mesh"), "mesh",
               "'" + c.scene.mesh + "' is neither sphere, torus nor a file (looked for " + resolved.string() + ")");
      c.scene.mesh = resolved.string();
    }
    // material_seed: which patches "patches" draws.
    const auto seed = static_cast<std::uint64_t>(s.integer("material_seed", 1, 0, 1'000'000'000));
    c.scene.material = read_material(s, "material", seed);
    c.scene.radius = s.number("radius_mm", 100, 0.1, 1e5) / 1000.0;
    c.scene.up = s.choice("up", c.scene.up);
    c.scene.turn = s.number("turn_deg", 0, -360, 360) * kDeg;
    const auto offset = s.triple("offset_mm", {0, 0, 0}, -1e4, 1e4);
    c.scene.offset = Eigen::Vector3d(offset[0], offset[1], offset[2]) / 1000.0;
    s.no_unknown_keys();
  }
  t.no_unknown_keys();
  return c;
}

SimConfig SimConfig::load(const std::filesystem::path& path) {
  return parse(base::config::read_file(path, "rig configuration"), path.string());
}

}  // namespace gonio::sim
