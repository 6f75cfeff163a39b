#pragma once
// goniod's HTTP API, v1 (openapi.json beside the sources is the contract): the engine's calls as
// routes over TCP and over a Unix socket, and its events as Server-Sent Events. No logic of its
// own: every route checks its input, calls one ScanEngine call and maps what it throws to a
// status (ScanError 409, ConfigError 400, AxisFault 422, an unreachable rig 503, an unknown
// scan 404). Every error is {"error": {"code": "...", "message": "..."}}.
//
// A scan's mesh comes by path (inside [api] mesh_dirs) or uploaded with it: POST /v1/scans as
// multipart/form-data, a part "spec" (the TOML) and a part "mesh" (the file, at most
// max_mesh_bytes) whose file name the spec's [object] mesh names; kept in its own folder under
// ServerOptions::uploads, read before the scan is created (a bad mesh: 422 naming the problem).
//
// Auth (access.h): over TCP every POST and DELETE needs "Authorization: Bearer <token>" of a
// token whose role the route needs (401 without one, 403 naming the role with too low a one);
// a GET needs none, but a token it brings must be valid, and GET /v1/audit needs an admin's. The
// Unix socket is guarded by its file mode (0660) and group instead. No CORS headers are sent.
//
// Audit: every POST and DELETE is written to the journal's audit trail before it acts, its
// outcome after (journal.h, AuditEntry). The e-stop acts first and is written after; it, abort
// and pause act even when the trail cannot be written (a full disk), which is then logged.
//
// TLS: with ServerOptions::tls, TCP speaks only TLS (1.2 or later).

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "gonio/api/access.h"
#include "gonio/api/event_bus.h"
#include "gonio/daemon/daemon_config.h"
#include "gonio/daemon/scan_engine.h"

namespace gonio::api {

// goniod cannot serve the API as configured (a port taken, a socket path in use); what() says
// which and why.
class ApiError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ServerOptions {
  daemon::ApiConfig config;
  bool tcp = true;                          // serve config.bind:config.port
  std::filesystem::path socket;             // serve this Unix socket; empty: none
  std::vector<ApiToken> tokens;             // what TCP's calls may bear; TCP needs one at least
  std::filesystem::path tls_cert, tls_key;  // both: TCP is TLS (check_tls_files first); neither: plain
  int fit_atlas = 0;              // the reconstruction's atlas: its results under scans/<id>/fit/<atlas>/; 0: none
  std::filesystem::path uploads;  // meshes uploaded with their scans are kept here; empty: uploads refused
};

class ApiServer {
 public:
  // Binds every listener before returning (so port() is ready), then serves on threads of its
  // own. Throws ApiError.
  ApiServer(daemon::ScanEngine& engine, EventBus& bus, ServerOptions options);
  ~ApiServer();  // stop()s
  ApiServer(const ApiServer&) = delete;
  ApiServer& operator=(const ApiServer&) = delete;

  int port() const;  // the TCP port bound; 0 without TCP
  const std::filesystem::path& socket() const;

  // A listener's connections now and since start (docs/api.md, "Connections, and what the e-stop is guaranteed").
  struct Load {
    int connections = 0, busy_workers = 0;
    long refused = 0, head_timeouts = 0, slow_bodies = 0, abandoned = 0, failed_handshakes = 0;
  };
  Load load(bool tcp) const;  // of the TCP listener, or of the socket's
  // Closes the bus (ending every event stream), stops listening and joins. Idempotent.
  void stop();

  struct Route {
    std::string method;  // GET | POST | DELETE
    std::string path;    // as in the OpenAPI document: /v1/scans/{id}
    Role role;           // the least role that may call it over TCP (a GET below admin: anyone)
    bool mutating() const { return method != "GET"; }  // needs a token, and is audited
  };
  static const std::vector<Route>& routes();
  static const std::string& openapi();  // the OpenAPI 3.1 document served at /v1/openapi.json

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The token in `file` (one line, at least 32 characters), or a new random one written there
// with mode 0600 where the file does not exist. Refuses a file that others may read, or that
// holds no usable token. Throws ApiError.
std::string load_or_create_token(const std::filesystem::path& file);

// The tokens TCP takes as `c` says: tokens_file's, and the single operator token of token_file
// (made at first start, default_token_file where empty) unless tokens_file is given alone. Sets
// `described` to where they came from. Throws ApiError.
std::vector<ApiToken> configured_tokens(const daemon::ApiConfig& c, const std::filesystem::path& state_dir,
                                        std::string& described);

// Refuses TLS files goniod should not serve from: missing, unreadable, or a key others may read
// (a certificate is public; its key is not). Throws ApiError naming the file. The pair is
// checked when the server loads them.
void check_tls_files(const std::filesystem::path& cert, const std::filesystem::path& key);

// Where goniod serves its socket unless configured: $RUNTIME_DIRECTORY/goniod.sock (systemd's
// RuntimeDirectory=), else <state_dir>/goniod.sock.
std::filesystem::path default_socket(const std::filesystem::path& state_dir);
// <state_dir>/api-token.
std::filesystem::path default_token_file(const std::filesystem::path& state_dir);

}  // namespace gonio::api
