#pragma once
// goniod's own configuration (config/goniod.toml documents every key and its default): which rig
// file, where the state lives, the evaluator scans use unless they name one, the log level.

#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>

#include "gonio/planner/evaluator.h"

namespace gonio::daemon {

// The [api] table: where goniod's HTTP API listens and what it accepts (daemon/api/).
struct ApiConfig {
  int port = 7341;                   // TCP port on `bind`; 0: any free port
  std::string bind = "127.0.0.1";    // another address than loopback needs a token file and TLS
  std::filesystem::path socket;      // empty: $RUNTIME_DIRECTORY/goniod.sock, else <state_dir>/goniod.sock
  std::filesystem::path token_file;  // one operator token; empty: <state_dir>/api-token, made at first start
  std::filesystem::path
      tokens_file;  // named tokens with roles (gonio/api/access.h); replaces token_file unless both are given
  std::filesystem::path tls_cert, tls_key;       // PEM: TCP speaks TLS; both or neither
  bool insecure_plaintext = false;               // off loopback without TLS, said in so many words
  std::vector<std::filesystem::path> mesh_dirs;  // the only folders a scan's mesh may come from
  std::size_t max_body_bytes = 1 << 20;
  std::size_t max_mesh_bytes = 64 << 20;  // a mesh uploaded with POST /v1/scans
  int max_uploads = 2;                    // bodies over max_body_bytes read at once (each is held in memory)
  int threads = 32;                       // requests served at once (an event stream holds one)
  int max_event_clients = 24;             // event streams at once, fewer than threads
  double timeout_s = 5.0;  // one read or write waiting; a kept-alive connection waiting for its next request
  // Slow clients: a request's head must be whole within header_timeout_s of its connection (or,
  // kept alive, of its first byte), and its body average min_body_rate once that long has passed.
  double header_timeout_s = 2.0;
  double min_body_rate = 4096;          // bytes per second
  int max_connections = 256;            // connections open at once on each listener; more: 503
  int max_client_connections = 128;     // of those, from one address (the Unix socket is one)
  int event_window = 4096;              // events kept for clients that reconnect with Last-Event-ID
  double idempotency_window_s = 86400;  // an Idempotency-Key's reply is kept this long
  double audit_days = 365;              // audit entries older than this are removed at each start
};

// Whether `address` is a loopback address (127.0.0.0/8, ::1, localhost).
bool is_loopback(const std::string& address);

struct DaemonConfig {
  std::filesystem::path rig;        // the rig file; relative paths from the daemon file's folder
  std::filesystem::path state_dir;  // empty: default_state_dir()
  planner::EvaluatorKind evaluator = planner::EvaluatorKind::automatic;
  std::string log_level = "info";
  double sim_time_scale = 0.0;  // --sim only: simulated seconds per second (0: the rig file's)
  // A running scan with no view planned, moved to, captured or committed for this long is
  // stuck: the watchdog pings stop (systemd restarts goniod, which resumes the scan).
  double watchdog_stall_s = 600.0;
  ApiConfig api;

  // Strict: throws base::ConfigError naming the file, line and key.
  static DaemonConfig load(const std::filesystem::path& path);
  static DaemonConfig parse(const std::string& text, const std::string& source_name,
                            const std::filesystem::path& base = {});
};

// $STATE_DIRECTORY (systemd's StateDirectory=), else $XDG_STATE_HOME/gonio, else
// ~/.local/state/gonio.
std::filesystem::path default_state_dir();

}  // namespace gonio::daemon
