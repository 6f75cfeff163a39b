#include "gonio/daemon/daemon_config.h"

#include <arpa/inet.h>
#include <netinet/in.h>

#include <algorithm>
#include <cstdlib>
#include <functional>
#include <sstream>

#include "gonio/base/config_table.h"

namespace gonio::daemon {

namespace {

using base::config::Table;

void parse_api(Table& top, ApiConfig& a,
               const std::function<std::filesystem::path(const std::filesystem::path&)>& resolve) {
  if (!top.has("api")) return;
  Table t = top.subtable("api");
  a.port = t.integer("port", a.port, 0, 65535);
  a.bind = t.text("bind", a.bind);
  if (a.bind.empty()) t.fail(t.find("bind"), "bind", "must be an address");
  a.socket = resolve(t.text("socket", ""));
  a.token_file = resolve(t.text("token_file", ""));
  a.tokens_file = resolve(t.text("tokens_file", ""));
  a.tls_cert = resolve(t.text("tls_cert", ""));
  a.tls_key = resolve(t.text("tls_key", ""));
  if (a.tls_cert.empty() != a.tls_key.empty())
    t.fail(t.find(a.tls_cert.empty() ? "tls_key" : "tls_cert"), a.tls_cert.empty() ? "tls_key" : "tls_cert",
           "tls_cert and tls_key go together: give both (PEM files) or neither");
  a.insecure_plaintext = t.flag("insecure_plaintext", false);
  if (!is_loopback(a.bind) && a.token_file.empty() && a.tokens_file.empty())
    t.fail(t.find("bind"), "bind",
           "'" + a.bind + "' is not a loopback address: serving it needs tokens_file (or token_file) set");
  if (!is_loopback(a.bind) && a.tls_cert.empty() && !a.insecure_plaintext)
    t.fail(t.find("bind"), "bind",
           "'" + a.bind +
               "' is not a loopback address: serving it needs tls_cert and tls_key, or insecure_plaintext = true "
               "(tokens and frames then cross the network in plain text)");
  if (const toml::node* dirs = t.find("mesh_dirs")) {
    if (!dirs->is_array()) t.fail(dirs, "mesh_dirs", "must be an array of folders");
    for (const auto& d : *dirs->as_array()) {
      if (!d.is_string() || d.value<std::string>()->empty()) t.fail(&d, "mesh_dirs", "must be an array of folders");
      a.mesh_dirs.push_back(resolve(*d.value<std::string>()));
    }
  }
  a.max_body_bytes =
      static_cast<std::size_t>(t.number("max_body_bytes", static_cast<double>(a.max_body_bytes), 1024, 1 << 30));
  a.max_mesh_bytes =
      static_cast<std::size_t>(t.number("max_mesh_bytes", static_cast<double>(a.max_mesh_bytes), 1024, 1 << 30));
  a.max_uploads = t.integer("max_uploads", a.max_uploads, 1, 64);
  a.threads = t.integer("threads", a.threads, 2, 1024);
  a.max_event_clients = t.integer("max_event_clients", a.max_event_clients, 0, 1023);
  if (a.max_event_clients >= a.threads)
    t.fail(t.find("max_event_clients"), "max_event_clients",
           "must be fewer than threads (" + std::to_string(a.threads) + "): each stream holds a thread");
  a.timeout_s = t.number("timeout_s", a.timeout_s, 0.1, 3600);
  a.header_timeout_s = t.number("header_timeout_s", a.header_timeout_s, 0.05, 600);
  a.min_body_rate = t.number("min_body_rate", a.min_body_rate, 0, 1e12);
  a.max_connections = t.integer("max_connections", a.max_connections, 1, 65536);
  a.max_client_connections = t.integer("max_client_connections", a.max_client_connections, 1, 65536);
  if (a.max_client_connections > a.max_connections)
    t.fail(t.find("max_client_connections"), "max_client_connections",
           "must be at most max_connections (" + std::to_string(a.max_connections) + ")");
  a.event_window = t.integer("event_window", a.event_window, 1, 1 << 20);
  a.idempotency_window_s = t.number("idempotency_window_s", a.idempotency_window_s, 1, 365 * 86400.0);
  a.audit_days = t.number("audit_days", a.audit_days, 1, 36500);
  t.no_unknown_keys();
}

}  // namespace

bool is_loopback(const std::string& address) {
  in_addr v4{};
  if (inet_pton(AF_INET, address.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  if (inet_pton(AF_INET6, address.c_str(), &v6) == 1) return IN6_IS_ADDR_LOOPBACK(&v6);
  return address == "localhost";
}

DaemonConfig DaemonConfig::parse(const std::string& text, const std::string& file, const std::filesystem::path& base) {
  const toml::table root = base::config::parse(text, file);
  base::config::Table t(root, "", file);
  DaemonConfig c;
  auto resolve = [&](const std::filesystem::path& p) {
    return p.empty() || p.is_absolute() || base.empty() ? p : (base / p).lexically_normal();
  };
  c.rig = resolve(t.text("rig", ""));
  c.state_dir = resolve(t.text("state_dir", ""));
  c.evaluator = t.choice("evaluator", c.evaluator);
  c.log_level = t.text("log_level", c.log_level);
  static const char* levels[] = {"trace", "debug", "info", "warn", "error", "critical", "off"};
  if (std::find(std::begin(levels), std::end(levels), c.log_level) == std::end(levels))
    t.fail(t.find("log_level"), "log_level", "must be trace, debug, info, warn, error, critical or off");
  c.sim_time_scale = t.number("sim_time_scale", 0, 0, 1e4);
  c.watchdog_stall_s = t.number("watchdog_stall_s", c.watchdog_stall_s, 1, 1e6);
  parse_api(t, c.api, resolve);
  t.no_unknown_keys();
  return c;
}

DaemonConfig DaemonConfig::load(const std::filesystem::path& path) {
  return parse(base::config::read_file(path, "daemon configuration"), path.string(), path.parent_path());
}

std::filesystem::path default_state_dir() {
  if (const char* s = std::getenv("STATE_DIRECTORY"); s && *s) return s;
  if (const char* s = std::getenv("XDG_STATE_HOME"); s && *s) return std::filesystem::path(s) / "gonio";
  if (const char* h = std::getenv("HOME"); h && *h) return std::filesystem::path(h) / ".local/state/gonio";
  return "gonio-state";
}

}  // namespace gonio::daemon
