#include "gonio/daemon/daemon_config.h"

#include <algorithm>
#include <cstdlib>
#include <sstream>

#include "gonio/drivers/config_table.h"

namespace gonio::daemon {

DaemonConfig DaemonConfig::parse(const std::string& text, const std::string& file, const std::filesystem::path& base) {
  const toml::table root = drivers::config::parse(text, file);
  drivers::config::Table t(root, "", file);
  DaemonConfig c;
  auto path = [&](const std::string& key) {
    const std::filesystem::path p = t.text(key, "");
    return p.empty() || p.is_absolute() || base.empty() ? p : (base / p).lexically_normal();
  };
  c.rig = path("rig");
  c.state_dir = path("state_dir");
  c.evaluator = t.text("evaluator", c.evaluator);
  if (c.evaluator != "auto" && c.evaluator != "cpu" && c.evaluator != "gpu")
    t.fail(t.find("evaluator"), "evaluator", "must be cpu, gpu or auto, not '" + c.evaluator + "'");
  c.log_level = t.text("log_level", c.log_level);
  static const char* levels[] = {"trace", "debug", "info", "warn", "error", "critical", "off"};
  if (std::find(std::begin(levels), std::end(levels), c.log_level) == std::end(levels))
    t.fail(t.find("log_level"), "log_level", "must be trace, debug, info, warn, error, critical or off");
  c.sim_time_scale = t.number("sim_time_scale", 0, 0, 1e4);
  t.no_unknown_keys();
  return c;
}

DaemonConfig DaemonConfig::load(const std::filesystem::path& path) {
  return parse(drivers::config::read_file(path, "daemon configuration"), path.string(), path.parent_path());
}

std::filesystem::path default_state_dir() {
  if (const char* s = std::getenv("STATE_DIRECTORY"); s && *s) return s;
  if (const char* s = std::getenv("XDG_STATE_HOME"); s && *s) return std::filesystem::path(s) / "gonio";
  if (const char* h = std::getenv("HOME"); h && *h) return std::filesystem::path(h) / ".local/state/gonio";
  return "gonio-state";
}

}  // namespace gonio::daemon
