#pragma once
// goniod's own configuration (config/goniod.toml documents every key and its default): which rig
// file, where the state lives, the evaluator scans use unless they name one, the log level.

#include <filesystem>
#include <string>

namespace gonio::daemon {

struct DaemonConfig {
  std::filesystem::path rig;        // the rig file; relative paths from the daemon file's folder
  std::filesystem::path state_dir;  // empty: default_state_dir()
  std::string evaluator = "auto";
  std::string log_level = "info";
  double sim_time_scale = 0.0;      // --sim only: simulated seconds per second (0: the rig file's)

  // Strict: throws drivers::ConfigError naming the file, line and key.
  static DaemonConfig load(const std::filesystem::path& path);
  static DaemonConfig parse(const std::string& text, const std::string& source_name,
                            const std::filesystem::path& base = {});
};

// $STATE_DIRECTORY (systemd's StateDirectory=), else $XDG_STATE_HOME/gonio, else
// ~/.local/state/gonio.
std::filesystem::path default_state_dir();

}  // namespace gonio::daemon
