#include "gonio/api/server.h"

#include <fcntl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <numbers>
#include <optional>
#include <set>
#include <span>
#include <sstream>
#include <string_view>
#include <thread>

#include <httplib.h>
#include <openssl/sha.h>

#include "connections.h"
#include "gonio_dashboard.h"

#include "gonio/api/client.h"

#include "gonio/base/input.h"
#include "gonio/base/log.h"
#include "gonio/daemon/bounded_queue.h"
#include "gonio/daemon/scan_spec.h"
#include "gonio/geometry/mesh.h"
#include "gonio/imaging/camera.h"
#include "gonio/light/light.h"
#include "gonio/motion/modbus_axis.h"
#include "gonio/motion/modbus_link.h"

namespace gonio::api {

extern const char* const kOpenApiDocument;  // openapi.json, embedded by CMake

namespace {

namespace fs = std::filesystem;
namespace gd = gonio::drivers;
namespace gdm = gonio::daemon;
using nlohmann::json;

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr int kMaxJsonDepth = 16;
constexpr auto kKeepAlive = std::chrono::seconds(10);  // a comment on a quiet event stream

// A refusal with its status and code, thrown by the routes' input checks.
struct HttpError : std::runtime_error {
  int status;
  std::string code;
  HttpError(int s, std::string c, const std::string& message)
      : std::runtime_error(base::visible(message)), status(s), code(std::move(c)) {}
};

void send_error(httplib::Response& res, int status, const std::string& code, const std::string& message,
                json extra = json::object()) {
  extra["error"] = {{"code", code}, {"message", message}};
  res.status = status;
  // A message may quote what the client sent: bytes that are not UTF-8 are replaced, not thrown on.
  res.set_content(extra.dump(-1, ' ', false, json::error_handler_t::replace), "application/json");
}

void send_json(httplib::Response& res, const json& body, int status = 200) {
  res.status = status;
  res.set_content(body.dump(-1, ' ', false, json::error_handler_t::replace), "application/json");
}

// A request body as JSON: an object (an empty body is {}), nested at most kMaxJsonDepth deep.
json parse_body(const std::string& body) {
  if (body.find_first_not_of(" \t\r\n") == std::string::npos) return json::object();
  json j;
  try {
    j = json::parse(body, [](int depth, json::parse_event_t, json&) {
      if (depth > kMaxJsonDepth)
        throw HttpError(400, "bad_json", "the body is nested deeper than " + std::to_string(kMaxJsonDepth));
      return true;
    });
  } catch (const json::exception& e) {  // a syntax error, or a number beyond a double (out_of_range)
    throw HttpError(400, "bad_json", std::string("the body is not JSON goniod can read: ") + e.what());
  }
  if (!j.is_object()) throw HttpError(400, "bad_json", "the body must be a JSON object");
  return j;
}

// Reads the keys of a JSON object body strictly: types and ranges checked, the rest refused.
class Fields {
 public:
  explicit Fields(const json& j) : j_(j) {}
  const json* find(const std::string& key) {
    used_.insert(key);
    auto it = j_.find(key);
    return it == j_.end() ? nullptr : &*it;
  }
  double number(const std::string& key, double fallback, double lo, double hi, bool required = false) {
    const json* v = find(key);
    if (!v) {
      if (required) throw HttpError(400, "bad_request", key + ": missing");
      return fallback;
    }
    if (!v->is_number()) throw HttpError(400, "bad_request", key + ": must be a number, not " + v->dump());
    const double x = v->get<double>();
    if (!std::isfinite(x) || x < lo || x > hi) {
      std::ostringstream s;
      s << key << ": " << v->dump() << " is out of range [" << lo << ", " << hi << "]";
      throw HttpError(400, "bad_request", s.str());
    }
    return x;
  }
  int integer(const std::string& key, int fallback, int lo, int hi) {
    const json* v = find(key);
    if (!v) return fallback;
    if (!v->is_number_integer()) throw HttpError(400, "bad_request", key + ": must be an integer, not " + v->dump());
    const auto x = v->get<std::int64_t>();
    if (x < lo || x > hi)
      throw HttpError(
          400, "bad_request",
          key + ": " + std::to_string(x) + " is out of range [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
    return static_cast<int>(x);
  }
  std::string text(const std::string& key, bool required) {
    const json* v = find(key);
    if (!v) {
      if (required) throw HttpError(400, "bad_request", key + ": missing");
      return {};
    }
    if (!v->is_string()) throw HttpError(400, "bad_request", key + ": must be a string, not " + v->dump());
    const std::string s = v->get<std::string>();
    if (s != base::visible(s)) throw HttpError(400, "bad_request", key + ": '" + s + "' holds a control character");
    return s;
  }
  bool flag(const std::string& key, bool fallback) {
    const json* v = find(key);
    if (!v) return fallback;
    if (!v->is_boolean()) throw HttpError(400, "bad_request", key + ": must be true or false, not " + v->dump());
    return v->get<bool>();
  }
  Eigen::Vector3d direction(const std::string& key) {
    const json* v = find(key);
    if (!v) throw HttpError(400, "bad_request", key + ": missing");
    try {
      return base::unit_direction(base::read_vec(*v, key), key);
    } catch (const std::invalid_argument& e) {
      throw HttpError(400, "bad_request", e.what());
    }
  }
  void no_unknown_keys() const {
    for (const auto& [k, v] : j_.items())
      if (!used_.count(k)) throw HttpError(400, "bad_request", k + ": unknown key");
  }

 private:
  const json& j_;
  std::set<std::string> used_;
};

// A decimal integer path segment in [0, hi]; anything else is no such resource.
int path_index(const std::string& s, int hi, const std::string& what) {
  int v = -1;
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (s.empty() || ec != std::errc() || p != s.data() + s.size() || v < 0 || v > hi)
    throw HttpError(404, "no_view", what + " '" + s + "' is not a view index");
  return v;
}

// `p` lies inside the folder `dir` (both made canonical: no "..", no symbolic link out).
bool inside(const fs::path& p, const fs::path& dir) {
  std::error_code ec;
  const fs::path cp = fs::weakly_canonical(p, ec);
  if (ec) return false;
  const fs::path cd = fs::weakly_canonical(dir, ec);
  if (ec) return false;
  auto d = cd.begin(), q = cp.begin();
  for (; d != cd.end(); ++d, ++q)
    if (q == cp.end() || *q != *d) return false;
  return q != cp.end();
}

std::string read_whole(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw HttpError(404, "no_file", "the view has no file '" + p.filename().string() + "'");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Bytes as two lowercase hex digits each.
std::string hex(std::span<const unsigned char> bytes) {
  static const char* digits = "0123456789abcdef";
  std::string out;
  for (unsigned char b : bytes) out += {digits[b >> 4], digits[b & 15]};
  return out;
}

// n random bytes from /dev/urandom as 2n hex digits.
std::string random_hex(std::size_t n) {
  std::vector<unsigned char> random(n);
  std::ifstream urandom("/dev/urandom", std::ios::binary);
  if (!urandom.read(reinterpret_cast<char*>(random.data()), static_cast<std::streamsize>(n)))
    throw ApiError("cannot read /dev/urandom");
  return hex(random);
}

std::string sse(const Event& e) {
  return "id: " + std::to_string(e.id) + "\nevent: " + e.type + "\ndata: " + e.data.dump() + "\n\n";
}

}  // namespace

struct ApiServer::Impl {
  gdm::ScanEngine& engine;
  EventBus& bus;
  ServerOptions options;
  std::shared_ptr<spdlog::logger> log = base::logger("api");
  const std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();
  std::atomic<int> streams{0};

  struct Listener {
    explicit Listener(const daemon::ApiConfig& c)
        : http({.workers = c.threads,
                .max_connections = c.max_connections,
                .max_per_client = c.max_client_connections,
                .header_timeout_s = c.header_timeout_s,
                .min_body_rate = c.min_body_rate,
                .timeout_s = c.timeout_s,
                .keep_alive_s = c.timeout_s,
                .keep_alive_max = 100,
                .large_body_bytes = c.max_body_bytes,
                .max_large_bodies = c.max_uploads,
                .max_request_body = c.max_body_bytes + c.max_mesh_bytes + (64 << 10)}) {}  // with multipart's framing
    GuardedServer http;
    std::thread thread;
    bool tcp = false;
  };
  std::vector<std::unique_ptr<Listener>> listeners;
  // Audit writes that must not hold up a reply (the e-stop's), done in order on one thread.
  gdm::BoundedQueue<std::function<void()>> deferred{256};
  std::thread deferred_writer;
  int port = 0;
  std::atomic<bool> stopped{false};

  struct Call {
    const httplib::Request& req;
    httplib::Response& res;
    std::vector<std::string> params;  // the path's {…} segments, in order
  };
  using Handler = void (Impl::*)(Call&);
  struct Def {
    const char* method;
    const char* path;
    Role role;
    Handler handler;
    bool mutating() const { return std::string_view(method) != "GET"; }
  };
  static const std::vector<Def>& table();

  Impl(gdm::ScanEngine& e, EventBus& b, ServerOptions o) : engine(e), bus(b), options(std::move(o)) {}

  // --- dispatch ----------------------------------------------------------------------------

  void configure(httplib::Server& http, bool tcp) {
    const auto& c = options.config;
    // An upload carries a mesh; every other body is held to max_body_bytes in serve().
    http.set_payload_max_length(c.max_body_bytes + (options.uploads.empty() ? 0 : c.max_mesh_bytes));
    const auto t = std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::duration<double>(c.timeout_s));
    http.set_read_timeout(t);
    http.set_write_timeout(t);
    http.set_tcp_nodelay(true);  // else Nagle and delayed ACKs hold each small reply ~40 ms
    const httplib::Server::Handler dispatch = [this, tcp](const httplib::Request& req, httplib::Response& res) {
      serve(req, res, tcp);
    };
    http.Get(".*", dispatch).Post(".*", dispatch).Put(".*", dispatch).Patch(".*", dispatch);
    http.Delete(".*", dispatch).Options(".*", dispatch);
    // What httplib refuses itself (a huge body 413, a bad request line 400) gets the JSON form.
    http.set_error_handler([this](const httplib::Request& req, httplib::Response& res) {
      if (!res.body.empty()) return;
      if (res.status == 404)  // a path httplib's routes cannot match at all (a line break in it)
        return send_error(res, 404, "no_route", "no route " + req.method + " " + base::visible(req.path));
      const bool large = res.status == 413, long_uri = res.status == 414;
      // httplib refuses a body by its length without reading it: the connection ends after the
      // reply (its unread rest is drained, not taken for a request), and the client is told.
      if (large) res.set_header("Connection", "close");
      // httplib refuses a body over max_body_bytes + max_mesh_bytes: for an upload, that is its mesh's limit.
      const bool upload =
          req.get_header_value("Content-Type").rfind("multipart/form-data", 0) == 0 && !options.uploads.empty();
      send_error(res, res.status,
                 large      ? (upload ? "mesh_too_large" : "body_too_large")
                 : long_uri ? "uri_too_long"
                            : "bad_http",
                 large      ? (upload ? "the upload is over the size limit ([api] max_mesh_bytes for the mesh, " +
                                       std::to_string(options.config.max_mesh_bytes) +
                                       " bytes, with max_body_bytes for the spec)"
                                      : "the request body is over the size limit ([api] max_body_bytes, " +
                                       std::to_string(options.config.max_body_bytes) + " bytes)")
                 : long_uri ? "the request's path is too long"
                            : "the request is not one HTTP/1.1 request goniod can read (status " +
                                  std::to_string(res.status) + ")");
    });
    http.set_exception_handler([this](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
      try {
        std::rethrow_exception(ep);
      } catch (const std::exception& e) {
        log->error("unhandled: {}", e.what());
        send_error(res, 500, "internal", e.what());
      } catch (...) {
        send_error(res, 500, "internal", "an unknown exception");
      }
    });
  }

  static bool match(const std::string& pattern, const std::string& path, std::vector<std::string>& params) {
    params.clear();
    std::size_t i = 0, j = 0;
    while (i < pattern.size() && j <= path.size()) {
      if (pattern[i] == '{') {
        const std::size_t close = pattern.find('}', i);
        const std::size_t end = std::min(path.find('/', j), path.size());
        // a parameter ends at '/' or at the literal that follows it in the pattern (".png")
        std::string literal = pattern.substr(close + 1, pattern.find_first_of("/{", close + 1) - close - 1);
        std::size_t stop = end;
        if (!literal.empty()) {
          if (end - j <= literal.size() || path.compare(end - literal.size(), literal.size(), literal) != 0)
            return false;
          stop = end - literal.size();
        }
        if (stop == j) return false;
        params.push_back(path.substr(j, stop - j));
        i = close + 1;
        j = stop;
      } else {
        if (j >= path.size() || pattern[i] != path[j]) return false;
        ++i;
        ++j;
      }
    }
    return i == pattern.size() && j == path.size();
  }

  void serve(const httplib::Request& req, httplib::Response& res, bool tcp) {
    const Def* found = nullptr;
    std::vector<std::string> params;
    std::string allowed;
    const double when = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
    const Caller caller = identify(req, tcp);
    std::optional<std::int64_t> entry;   // this call's audit entry
    std::optional<std::string> claimed;  // the Idempotency-Key this call claimed
    bool replayed = false;               // the reply is the one recorded for its Idempotency-Key
    for (const auto& d : table()) {
      if (!match(d.path, req.path, params)) continue;
      if (req.method == d.method || (req.method == "HEAD" && std::string(d.method) == "GET")) {
        found = &d;
        break;
      }
      allowed += (allowed.empty() ? "" : ", ") + std::string(d.method);
    }
    try {
      if (!found) {
        if (!allowed.empty()) {
          res.set_header("Allow", allowed);
          throw HttpError(405, "method_not_allowed",
                          req.method + " is not allowed on " + req.path + " (allowed: " + allowed + ")");
        }
        throw HttpError(404, "no_route", "no route " + req.method + " " + req.path);
      }
      const bool estop = found->handler == &Impl::estop;
      if (req.body.size() > options.config.max_body_bytes &&
          !(req.is_multipart_form_data() && found->handler == &Impl::create))
        throw HttpError(413, "body_too_large",
                        "the request body is over the size limit ([api] max_body_bytes, " +
                            std::to_string(options.config.max_body_bytes) + " bytes)");
      // A call without a valid token is refused before anything is written: nobody without
      // one can fill the trail. A token's holder is on record, refused or not.
      if (tcp && !caller.role) authorise(*found, caller, res);
      // Written before the call acts (the e-stop's after: nothing goes before it).
      if (found->mutating() && !estop) entry = audit_begin(*found, params, caller, req);
      if (tcp) authorise(*found, caller, res);
      if (req.has_header("Idempotency-Key")) {
        claimed = claim_idempotency(*found, req, res);
        if (!claimed) replayed = true;
      }
      if (!replayed) {
        Call call{req, res, params};
        (this->*found->handler)(call);
      }
    } catch (const HttpError& e) {
      send_error(res, e.status, e.code, e.what());
    } catch (const gdm::ScanError& e) {
      send_error(res, 409, "conflict", e.what());
    } catch (const base::ConfigError& e) {
      send_error(res, 400, "bad_spec", e.what());
    } catch (const gd::DeviceError& e) {
      switch (e.kind()) {
        case gd::DeviceKind::motion:  // an axis refused or faulted: the request was wrong, or the rig needs a person
          bus.publish("fault", {{"source", "rig"}, {"message", e.what()}});
          send_error(res, 422, "axis_fault", e.what());
          break;
        case gd::DeviceKind::link:
          send_error(res, 503, "rig_unreachable", e.what());
          break;
        case gd::DeviceKind::camera:
          send_error(res, 503, "camera_fault", e.what());
          break;
        case gd::DeviceKind::light:
          send_error(res, 503, "light_fault", e.what());
          break;
      }
    } catch (const geometry::MeshError& e) {
      send_error(res, 400, "bad_mesh", e.what());
    } catch (const std::invalid_argument& e) {
      send_error(res, 400, "bad_request", e.what());
    } catch (const gdm::JournalError& e) {
      log->error("{} {}: {}", req.method, req.path, e.what());
      send_error(res, 500, "storage", e.what());
    } catch (const std::exception& e) {
      log->error("{} {}: {}", req.method, req.path, e.what());
      send_error(res, 500, "internal", e.what());
    }
    if (claimed) finish_idempotency(*claimed, res);
    if (entry) audit_end(*entry, res);
    // The e-stop's entry is written by the audit's own thread: its reply waits on no disk.
    if (found && found->handler == &Impl::estop && caller.role) {  // the socket's caller has one
      gdm::AuditEntry e = audit_entry(*found, params, caller, req);
      e.time = when;
      deferred.push([this, e = std::move(e), status = res.status, outcome = outcome_of(res)] {
        try {
          engine.journal().audit_end(engine.journal().audit_begin(e), status, outcome);
        } catch (const std::exception& err) {
          log->error("the e-stop at {:.3f} was done but is not in the audit trail: {}", e.time, err.what());
        }
      });
    }
    log->debug("{} {} {} {}", tcp ? "tcp" : "unix", req.method, req.path, res.status);
  }

  // --- who calls, and what they may do ------------------------------------------------------

  struct Caller {
    std::string who;  // the token's name, "socket (uid N)", or "" where no token came
    std::optional<Role> role;
    std::string address;
    bool bad_token = false;  // an Authorization header that names no token
  };

  Caller identify(const httplib::Request& req, bool tcp) const {
    const Peer& peer = current_peer();
    if (!tcp) return {"socket (uid " + std::to_string(peer.uid) + ")", Role::admin, "", false};
    Caller c{"", std::nullopt, peer.address, false};
    const std::string h = req.get_header_value("Authorization");
    if (h.empty()) return c;
    const std::string prefix = "Bearer ";
    const ApiToken* t = h.rfind(prefix, 0) == 0 ? find_token(options.tokens, h.substr(prefix.size())) : nullptr;
    if (!t) {
      c.bad_token = true;
      return c;
    }
    c.who = t->name;
    c.role = t->role;
    return c;
  }

  // Over TCP: a wrong token is refused anywhere; a POST or DELETE needs one; a role lower than
  // the route's is refused naming both.
  static void authorise(const Def& d, const Caller& c, httplib::Response& res) {
    if (c.bad_token) {
      res.set_header("WWW-Authenticate", "Bearer error=\"invalid_token\"");
      throw HttpError(401, "unauthorized", "the bearer token is wrong");
    }
    const bool anyone = !d.mutating() && d.role < Role::admin;
    if (anyone) return;
    if (!c.role) {
      res.set_header("WWW-Authenticate", "Bearer");
      throw HttpError(401, "unauthorized",
                      "this call needs the header 'Authorization: Bearer <token>' of a token with the role " +
                          std::string(to_string(d.role)) + " or higher (the tokens file, or the api token file)");
    }
    if (*c.role < d.role)
      throw HttpError(403, "forbidden",
                      std::string(d.method) + " " + d.path + " needs the role " + to_string(d.role) +
                          " or higher; the token '" + c.who + "' is an " + to_string(*c.role));
  }

  // --- Idempotency-Key ---------------------------------------------------------------------

  // The routes that take one: creating a scan, and its transitions.
  static bool takes_idempotency_key(const Def& d) {
    return d.handler == &Impl::create || d.handler == &Impl::transition<&gdm::ScanEngine::start> ||
           d.handler == &Impl::transition<&gdm::ScanEngine::pause> ||
           d.handler == &Impl::transition<&gdm::ScanEngine::resume> ||
           d.handler == &Impl::transition<&gdm::ScanEngine::abort>;
  }

  // SHA-256 of what the call asks, in hex: its method, path, media type and body; of a multipart
  // body (whose boundary differs from try to try) each part, by name.
  static std::string request_digest(const httplib::Request& req) {
    const std::string type = req.get_header_value("Content-Type");
    std::string text = req.method + "\n" + req.path + "\n" + type.substr(0, type.find(';')) + "\n";
    if (req.is_multipart_form_data()) {
      for (const auto& [name, part] : req.files)  // a multimap: in the order of their names
        text += name + "\n" + part.filename + "\n" + part.content_type + "\n" + std::to_string(part.content.size()) +
                "\n" + part.content + "\n";
    } else {
      text += req.body;
    }
    unsigned char d[SHA256_DIGEST_LENGTH];
    SHA256(reinterpret_cast<const unsigned char*>(text.data()), text.size(), d);
    return hex(d);
  }

  // The key claimed for this call; or nothing, the reply recorded for the key having been put
  // in `res` (the call is not done again). Throws HttpError for a key goniod cannot take.
  std::optional<std::string> claim_idempotency(const Def& d, const httplib::Request& req, httplib::Response& res) {
    const std::string key = req.get_header_value("Idempotency-Key");
    if (!takes_idempotency_key(d))
      throw HttpError(400, "bad_request",
                      "Idempotency-Key: " + std::string(d.method) + " " + d.path +
                          " takes none (POST /v1/scans and a scan's start, pause, resume and abort do)");
    const bool visible = std::all_of(key.begin(), key.end(), [](char ch) { return ch > 0x20 && ch < 0x7f; });
    if (key.empty() || key.size() > 255 || !visible)
      throw HttpError(400, "bad_request", "Idempotency-Key: must be 1 to 255 visible ASCII characters");
    const std::string digest = request_digest(req);
    const auto prior = engine.journal().idempotency_claim(key, digest, options.config.idempotency_window_s);
    if (!prior) return key;
    if (prior->request != digest)
      throw HttpError(422, "idempotency_key_reused",
                      "Idempotency-Key '" + key + "' was given with another request: a retry must repeat the call");
    if (!prior->status)
      throw HttpError(409, "idempotency_pending",
                      "Idempotency-Key '" + key +
                          "': its first call has not ended (or goniod stopped while serving it, so whether it acted "
                          "is unknown: see GET /v1/scans)");
    res.status = *prior->status;
    res.set_content(prior->body, "application/json");
    if (!prior->location.empty()) res.set_header("Location", prior->location);
    res.set_header("Idempotent-Replayed", "true");
    return std::nullopt;
  }

  // Records the reply for the key; a failure of goniod's own (5xx) frees the key for a retry.
  void finish_idempotency(const std::string& key, const httplib::Response& res) {
    try {
      if (res.status >= 500)
        engine.journal().idempotency_release(key);
      else
        engine.journal().idempotency_finish(key, res.status, res.body, res.get_header_value("Location"));
    } catch (const gdm::JournalError& e) {
      log->error("Idempotency-Key '{}': cannot record the reply ({}): a retry will be refused as pending", key,
                 e.what());
    }
  }

  // --- the audit trail ---------------------------------------------------------------------

  // The route's parameters by their names, and what the body asked (long text cut short; never
  // a header: the token stays out).
  static json audit_params(const Def& d, const std::vector<std::string>& params, const httplib::Request& req) {
    constexpr std::size_t kMaxText = 4096;
    auto cut = [](const std::string& t) { return t.size() <= kMaxText ? t : t.substr(0, kMaxText) + "…"; };
    json out = json::object();
    std::size_t k = 0;
    for (std::size_t at = 0; (at = std::string_view(d.path).find('{', at)) != std::string_view::npos; ++at) {
      const std::size_t close = std::string_view(d.path).find('}', at);
      if (k < params.size()) out[std::string(d.path + at + 1, close - at - 1)] = params[k++];
    }
    if (req.is_multipart_form_data()) {
      if (auto f = req.files.find("spec"); f != req.files.end()) out["spec"] = cut(f->second.content);
      if (auto f = req.files.find("mesh"); f != req.files.end())
        out["mesh"] = {{"file", f->second.filename}, {"bytes", f->second.content.size()}};
    } else if (!req.body.empty()) {
      json body;  // short JSON kept as JSON; anything else as (cut) text
      if (req.body.size() <= kMaxText) {
        try {
          body = parse_body(req.body);
        } catch (const HttpError&) {
          body = nullptr;
        }
      }
      out["body"] = body.is_object() ? body : json(cut(req.body));
    }
    return out;
  }

  // Throws HttpError 503 where the entry cannot be written and the call is not one that stops
  // the rig (those go on: stopping must not wait on a disk).
  static gdm::AuditEntry audit_entry(const Def& d, const std::vector<std::string>& params, const Caller& c,
                                     const httplib::Request& req) {
    gdm::AuditEntry e;
    e.who = c.who;
    e.role = c.role ? to_string(*c.role) : "";
    e.address = c.address;
    e.method = d.method;
    e.route = d.path;
    e.params = audit_params(d, params, req);
    return e;
  }

  std::optional<std::int64_t> audit_begin(const Def& d, const std::vector<std::string>& params, const Caller& c,
                                          const httplib::Request& req) {
    const gdm::AuditEntry e = audit_entry(d, params, c, req);
    try {
      return engine.journal().audit_begin(e);
    } catch (const gdm::JournalError& err) {
      const bool stops = d.handler == &Impl::estop || d.handler == &Impl::transition<&gdm::ScanEngine::abort> ||
                         d.handler == &Impl::transition<&gdm::ScanEngine::pause>;
      log->error("{} {}: cannot write the audit trail: {}", d.method, req.path, err.what());
      if (stops) return std::nullopt;
      throw HttpError(503, "storage",
                      std::string("goniod cannot record this call in its audit trail, so did nothing: ") + err.what());
    }
  }

  // "ok", or the refusal's "code: message".
  static std::string outcome_of(const httplib::Response& res) {
    if (res.status < 400) return "ok";
    const json body = json::parse(res.body, nullptr, false);
    return body.is_object() && body.contains("error") && body["error"].is_object()
               ? body["error"].value("code", "") + ": " + body["error"].value("message", "")
               : "HTTP " + std::to_string(res.status);
  }

  void audit_end(std::int64_t id, const httplib::Response& res) {
    const std::string outcome = outcome_of(res);
    try {
      engine.journal().audit_end(id, res.status, outcome);
    } catch (const gdm::JournalError& e) {
      log->error("audit entry {}: cannot write its outcome ({}): {}", id, outcome, e.what());
    }
  }

  // GET /v1/audit?since=&until=&route=&before=&limit=: newest first, a page at a time.
  void audit(Call& c) {
    gdm::AuditQuery q;
    auto number = [&](const char* key, double lo, double hi) -> std::optional<double> {
      if (!c.req.has_param(key)) return std::nullopt;
      const std::string v = c.req.get_param_value(key);
      double x = 0;
      const auto [p, ec] = std::from_chars(v.data(), v.data() + v.size(), x);
      if (v.empty() || ec != std::errc() || p != v.data() + v.size() || !std::isfinite(x) || x < lo || x > hi)
        throw HttpError(400, "bad_request", std::string(key) + ": '" + v + "' is not a number in its range");
      return x;
    };
    for (const auto& [k, v] : c.req.params)
      if (k != "since" && k != "until" && k != "route" && k != "before" && k != "limit")
        throw HttpError(400, "bad_request", k + ": unknown parameter (since, until, route, before, limit)");
    q.since = number("since", 0, 1e11).value_or(0);
    q.until = number("until", 0, 1e11).value_or(0);
    q.before = static_cast<std::int64_t>(number("before", 1, 9e15).value_or(0));
    q.limit = static_cast<int>(number("limit", 1, 1000).value_or(100));
    if (c.req.has_param("route")) {
      q.route = c.req.get_param_value("route");
      const bool known =
          std::any_of(table().begin(), table().end(), [&](const Def& d) { return d.mutating() && q.route == d.path; });
      if (!known)
        throw HttpError(
            400, "bad_request",
            "route: '" + q.route + "' is no audited route (a POST or DELETE path as the OpenAPI document names it)");
    }
    const auto entries = engine.journal().audit(q);
    json all = json::array();
    for (const auto& e : entries)
      all.push_back({{"id", e.id},
                     {"time", e.time},
                     {"who", e.who},
                     {"role", e.role.empty() ? json(nullptr) : json(e.role)},
                     {"address", e.address},
                     {"method", e.method},
                     {"route", e.route},
                     {"params", e.params},
                     {"status", e.status ? json(*e.status) : json(nullptr)},
                     {"outcome", e.outcome.empty() ? json(nullptr) : json(e.outcome)},
                     {"finished", e.finished > 0 ? json(e.finished) : json(nullptr)}});
    json next = nullptr;
    if (static_cast<int>(entries.size()) == q.limit && !entries.empty()) {
      std::string link = "/v1/audit?before=" + std::to_string(entries.back().id) + "&limit=" + std::to_string(q.limit);
      if (q.since > 0) link += "&since=" + c.req.get_param_value("since");
      if (q.until > 0) link += "&until=" + c.req.get_param_value("until");
      if (!q.route.empty()) link += "&route=" + query_escaped(q.route);
      next = link;
    }
    send_json(c.res, {{"entries", all}, {"next", next}});
  }

  static void no_body(const Call& c) {
    if (!parse_body(c.req.body).empty()) throw HttpError(400, "bad_request", "this call takes no body");
  }

  // The scan of the path, or 404.
  gdm::ScanInfo scan(const std::string& id) {
    try {
      return engine.info(id);
    } catch (const gdm::ScanError& e) {
      throw HttpError(404, "no_scan", e.what());
    }
  }

  // --- routes ------------------------------------------------------------------------------

  void status(Call& c) {
    json rig = {{"available", true}};
    try {
      json axes = json::array();
      std::istringstream lines(engine.rig_status());
      for (std::string l; std::getline(lines, l);)
        if (!l.empty()) axes.push_back(l);
      rig["axes"] = axes;
    } catch (const gdm::ScanError& e) {  // a scan holds the rig
      rig = {{"available", false}, {"message", e.what()}};
    } catch (const std::exception& e) {  // the rig does not answer
      rig = {{"available", false}, {"message", e.what()}};
    }
    const std::string fault = engine.storage_fault();
    const json storage = fault.empty() ? json{{"ok", true}} : json{{"ok", false}, {"message", fault}};
    json active = nullptr, queued = json::array();
    for (const auto& s : engine.scans()) {
      if (s.state == gdm::ScanState::running) active = to_json(s);
      if (s.state == gdm::ScanState::queued) queued.push_back(s.id);
    }
    send_json(c.res, {{"daemon",
                       {{"name", "goniod"},
                        {"api", "v1"},
                        {"uptime_s", std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count()},
                        {"last_event_id", bus.last_id()}}},
                      {"rig", rig},
                      {"storage", storage},
                      {"active", active},
                      {"queued", queued}});
  }

  template <class F>
  void rig_call(Call& c, const std::string& action, F&& f) {
    json result = f();
    bus.publish("rig", {{"action", action}});
    result["action"] = action;
    send_json(c.res, result);
  }

  void home(Call& c) {
    no_body(c);
    rig_call(c, "home", [&] {
      engine.home();
      return json::object();
    });
  }
  void jog(Call& c) {
    const json body = parse_body(c.req.body);
    Fields f(body);
    const std::string axis = f.text("axis", true);
    const double degrees = f.number("degrees", 0, -360, 360, true);
    f.no_unknown_keys();
    rig_call(c, "jog", [&] {
      engine.jog(axis, degrees * kDeg);
      return json{{"axis", axis}, {"degrees", degrees}};
    });
  }
  void move(Call& c) {
    const json body = parse_body(c.req.body);
    Fields f(body);
    const Eigen::Vector3d camera = f.direction("camera"), light = f.direction("light");
    f.no_unknown_keys();
    rig_call(c, "move", [&] {
      engine.move({camera, light});
      return json{{"camera", {camera.x(), camera.y(), camera.z()}}, {"light", {light.x(), light.y(), light.z()}}};
    });
  }
  void capture(Call& c) {
    const json body = parse_body(c.req.body);
    Fields f(body);
    rig::HdrSettings h;
    h.exposure = f.number("exposure_ms", 0, 0, 1e5) / 1000.0;
    h.frames = f.integer("hdr_frames", h.frames, 1, 15);
    h.step = f.number("hdr_step", h.step, 1.001, 16);
    h.dark_frames = f.flag("dark_frames", h.dark_frames);
    f.no_unknown_keys();
    rig_call(c, "capture", [&] {
      const rig::HdrCapture cap = engine.capture(h);
      return json{{"width", cap.image.width},
                  {"height", cap.image.height},
                  {"exposures_s", cap.exposures},
                  {"dark_frames", !cap.darks.empty()},
                  {"valid_fraction", cap.valid_fraction}};
    });
  }
  void estop(Call& c) {
    engine.estop();  // first, whatever the body holds
    bus.publish("estop", {{"source", "api"}});
    send_json(c.res, {{"action", "estop"}});
  }
  void clear(Call& c) {
    no_body(c);
    rig_call(c, "clear", [&] {
      engine.clear();
      return json::object();
    });
  }

  void create(Call& c) {
    if (c.req.is_multipart_form_data()) return create_with_upload(c);
    const auto& dirs = options.config.mesh_dirs;
    const fs::path base = dirs.empty() ? fs::path() : dirs.front();
    const gdm::ScanSpec spec = gdm::ScanSpec::parse(c.req.body, "request", base);
    const std::string& mesh = spec.object.mesh;
    if (!geometry::is_builtin_mesh(mesh)) {
      if (dirs.empty())
        throw HttpError(403, "mesh_not_allowed",
                        "[object] mesh: '" + mesh +
                            "': goniod takes no mesh files over the API "
                            "([api] mesh_dirs is empty): give a built-in shape (sphere, torus) or upload the mesh");
      const bool allowed = std::any_of(dirs.begin(), dirs.end(), [&](const fs::path& d) { return inside(mesh, d); });
      if (!allowed)
        throw HttpError(403, "mesh_not_allowed",
                        "[object] mesh: '" + mesh + "' is outside the mesh folders of [api] mesh_dirs");
    }
    created(c, engine.create(c.req.body, "request", base));
  }
  void created(Call& c, const std::string& id) {
    c.res.set_header("Location", "/v1/scans/" + id);
    send_json(c.res, to_json(engine.info(id)), 201);
  }
  // The spec and its mesh in one multipart request (server.h).
  void create_with_upload(Call& c) {
    if (options.uploads.empty()) throw HttpError(403, "uploads_off", "this goniod takes no uploaded meshes");
    for (const auto& [name, part] : c.req.files)
      if (name != "spec" && name != "mesh")
        throw HttpError(400, "bad_request",
                        "part '" + name + "': unknown (a scan upload has the parts 'spec' and 'mesh')");
    if (c.req.files.count("spec") != 1 || c.req.files.count("mesh") != 1)
      throw HttpError(400, "bad_request",
                      "a scan upload needs one part 'spec' (the TOML) and one part 'mesh' (the file)");
    const httplib::MultipartFormData& spec_part = c.req.files.find("spec")->second;  // not copied: a mesh may be large
    const httplib::MultipartFormData& mesh_part = c.req.files.find("mesh")->second;
    if (spec_part.content.size() > options.config.max_body_bytes)
      throw HttpError(413, "body_too_large", "the spec is over the size limit ([api] max_body_bytes)");
    if (mesh_part.content.size() > options.config.max_mesh_bytes)
      throw HttpError(413, "mesh_too_large",
                      "the mesh '" + mesh_part.filename + "' has " + std::to_string(mesh_part.content.size()) +
                          " bytes, over the limit of " + std::to_string(options.config.max_mesh_bytes) +
                          " ([api] max_mesh_bytes)");
    const std::string& file = mesh_part.filename;
    if (file.empty() || file.size() > 128 || file.front() == '.' || file.find_first_of("/\\") != std::string::npos ||
        std::any_of(file.begin(), file.end(), [](unsigned char ch) { return ch < 0x20 || ch == 0x7f; }))
      throw HttpError(422, "bad_mesh",
                      "the mesh part's file name '" + file + "' must be a plain file name (no folders, not hidden)");
    std::string ext = fs::path(file).extension().string();
    for (auto& ch : ext) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    if (ext != ".obj" && ext != ".ply" && ext != ".off" && ext != ".stl")
      throw HttpError(422, "bad_mesh", "the mesh '" + file + "' is not .obj, .ply, .off or .stl");
    // A folder of its own: two uploads of one name never meet.
    fs::path dir;
    for (int attempt = 0; dir.empty(); ++attempt) {
      const fs::path d = fs::absolute(options.uploads).lexically_normal() / random_hex(8);
      std::error_code ec;
      fs::create_directories(options.uploads, ec);
      if (fs::create_directory(d, ec))
        dir = d;
      else if (attempt > 8)
        throw HttpError(500, "storage",
                        "cannot make a folder under '" + options.uploads.string() + "': " + ec.message());
    }
    struct Cleanup {  // the upload goes unless a scan takes it
      fs::path dir;
      ~Cleanup() {
        std::error_code ec;
        if (!dir.empty()) fs::remove_all(dir, ec);
      }
    } cleanup{dir};
    const gdm::ScanSpec spec = gdm::ScanSpec::parse(spec_part.content, "spec", dir);
    if (spec.object.mesh != (dir / file).lexically_normal().string())
      throw HttpError(400, "bad_request",
                      "[object] mesh: '" + fs::path(spec.object.mesh).filename().string() +
                          "' is not the uploaded file: give mesh = \"" + file + "\"");
    {
      std::ofstream out(dir / file, std::ios::binary);
      out.write(mesh_part.content.data(), static_cast<std::streamsize>(mesh_part.content.size()));
      if (!out) throw HttpError(500, "storage", "cannot write the uploaded mesh under '" + dir.string() + "'");
    }
    try {
      const geometry::Mesh m = geometry::load_mesh(dir / file);
      if (m.triangles.empty()) throw geometry::MeshError(file + ": has no triangles");
    } catch (const geometry::MeshError& e) {
      std::string why = e.what();  // named as the client named it, not by where goniod keeps it
      for (std::size_t at; (at = why.find(dir.string() + "/")) != std::string::npos;)
        why.erase(at, dir.string().size() + 1);
      throw HttpError(422, "bad_mesh", why);
    }
    const std::string id = engine.create(spec_part.content, "upload " + file, dir);
    cleanup.dir.clear();
    log->info("scan {}: mesh {} uploaded ({} bytes) to {}", id, file, mesh_part.content.size(), dir.string());
    created(c, id);
  }
  void list(Call& c) {
    json all = json::array();
    for (const auto& s : engine.scans()) all.push_back(to_json(s));
    send_json(c.res, {{"scans", all}});
  }
  void show(Call& c) { send_json(c.res, to_json(scan(c.params[0]))); }
  void validate(Call& c) {
    no_body(c);
    scan(c.params[0]);
    const gdm::Validation v = engine.validate(c.params[0]);
    json body = {{"ok", v.ok()},
                 {"problems", v.problems},
                 {"predicted_s", v.predicted_seconds},
                 {"motion_s", v.motion_seconds},
                 {"exposure_s", v.exposure_seconds},
                 {"scan", to_json(engine.info(c.params[0]))}};
    if (v.ok()) return send_json(c.res, body);
    std::string all;
    for (const auto& p : v.problems) all += (all.empty() ? "" : "; ") + p;
    send_error(c.res, 422, "invalid_scan", all, body);
  }
  template <void (gdm::ScanEngine::*F)(const std::string&)>
  void transition(Call& c) {
    no_body(c);
    scan(c.params[0]);
    (engine.*F)(c.params[0]);
    send_json(c.res, to_json(engine.info(c.params[0])));
  }
  void remove(Call& c) {
    no_body(c);
    scan(c.params[0]);
    const auto row = engine.journal().scan(c.params[0]);
    const fs::path upload = row ? upload_folder(row->spec).value_or(fs::path()) : fs::path();
    engine.remove(c.params[0]);
    if (!upload.empty()) {
      std::error_code ec;
      fs::remove_all(upload, ec);
      if (ec)
        log->error("scan {}: cannot remove its uploaded mesh's folder {}: {}", c.params[0], upload.string(),
                   ec.message());
    }
    send_json(c.res, {{"deleted", c.params[0]}});
  }

  // The folder under options.uploads that a scan's mesh was uploaded to; empty where it was not
  // uploaded; nullopt where the spec no longer parses (so which it is cannot be told).
  std::optional<fs::path> upload_folder(const std::string& spec_text) const {
    if (options.uploads.empty()) return fs::path();
    fs::path mesh;
    try {
      mesh = gdm::ScanSpec::parse(spec_text, "journal").object.mesh;
    } catch (const std::exception&) {
      return std::nullopt;
    }
    if (!inside(mesh, options.uploads)) return fs::path();
    const fs::path root = fs::weakly_canonical(options.uploads);
    return root / fs::weakly_canonical(mesh).lexically_relative(root).begin()->string();
  }

  // Removes the upload folders no journalled scan refers to (a scan deleted while goniod was
  // stopped, an upload cut short by a crash).
  void remove_orphaned_uploads() {
    std::error_code ec;
    if (options.uploads.empty() || !fs::is_directory(options.uploads, ec)) return;
    std::set<fs::path> kept;
    for (const auto& r : engine.journal().scans()) {
      const auto folder = upload_folder(r.spec);
      if (!folder) {  // a spec this goniod cannot read: nothing is taken for an orphan
        log->warn("scan {}: its spec does not parse here, so no upload is removed as orphaned", r.id);
        return;
      }
      kept.insert(*folder);
    }
    const fs::path root = fs::weakly_canonical(options.uploads, ec);
    for (const auto& e : fs::directory_iterator(options.uploads, ec)) {
      if (e.is_symlink(ec)) continue;  // goniod makes none: not its to remove
      const fs::path d = root / e.path().filename();
      if (kept.count(d)) continue;
      fs::remove_all(d, ec);
      if (ec)
        log->error("cannot remove the orphaned upload {}: {}", d.string(), ec.message());
      else
        log->info("removed the orphaned upload {}", d.string());
    }
  }
  void views(Call& c) {
    scan(c.params[0]);
    json all = json::array();
    for (const auto& v : engine.views(c.params[0])) all.push_back({{"index", v.index}, {"record", v.record}});
    send_json(c.res, {{"scan", c.params[0]}, {"views", all}});
  }
  // A committed view's folder and its record, or 404.
  std::pair<fs::path, json> view(const Call& c) {
    const std::string& id = c.params[0];
    scan(id);
    const int n = path_index(c.params[1], 99999, "view");
    for (const auto& v : engine.views(id))
      if (v.index == n) return {engine.journal().view_dir(id, n), v.record};
    throw HttpError(404, "no_view", "scan " + id + " has no committed view " + std::to_string(n));
  }
  void frame_png(Call& c) {
    const auto [dir, record] = view(c);
    // The middle of the bracket (before any extension): the exposure the scan asked for.
    const std::size_t frames =
        record.value("hdr_frames", record.contains("exposures_s") ? record.at("exposures_s").size() : 1);
    c.res.set_content(read_whole(dir / ("lit_" + std::to_string(frames / 2) + ".png")), "image/png");
  }
  void frame_exr(Call& c) {
    const auto [dir, record] = view(c);
    c.res.set_content(read_whole(dir / "radiance.exr"), "image/x-exr");
  }
  // The reconstruction's results, where goniod fits (--fit-atlas): written after each view.
  fs::path fit_file(const Call& c, const std::string& name) {
    const std::string& id = c.params[0];
    scan(id);
    if (options.fit_atlas <= 0) throw HttpError(404, "no_fit", "goniod fits no scan (--fit-atlas 0)");
    const fs::path p = engine.journal().scan_dir(id) / "fit" / std::to_string(options.fit_atlas) / name;
    if (!fs::exists(p)) throw HttpError(404, "no_fit", "scan " + id + " has no fitted " + name + " yet");
    return p;
  }
  void uncertainty_map(Call& c) { c.res.set_content(read_whole(fit_file(c, "uncertainty.png")), "image/png"); }
  void rank_map(Call& c) { c.res.set_content(read_whole(fit_file(c, "rank.png")), "image/png"); }
  void fit_result(Call& c) {
    static const std::vector<std::pair<std::string, std::string>> files = {
        {"svbrdf.exr", "image/x-exr"}, {"diffuse.png", "image/png"}, {"fitted.png", "image/png"},
        {"object.obj", "model/obj"},   {"object.mtl", "model/mtl"},  {"report.json", "application/json"},
        {"report.png", "image/png"}};
    for (const auto& [name, type] : files)
      if (c.params[1] == name) return c.res.set_content(read_whole(fit_file(c, name)), type);
    throw HttpError(404, "no_file",
                    "no fitted result '" + c.params[1] +
                        "' (svbrdf.exr, diffuse.png, fitted.png, object.obj, object.mtl, report.json, report.png)");
  }
  void document(Call& c) { c.res.set_content(kOpenApiDocument, "application/json"); }

  // The planner's uncertainty on the mesh (the dashboard's picture): flat arrays, per triangle.
  void surface(Call& c) {
    const gdm::ScanInfo info = scan(c.params[0]);
    const auto s = engine.surface(info.id);
    if (!s) throw HttpError(404, "no_surface", "scan " + info.id + " has planned no view since goniod started");
    // Rounded: 1e-5 of the bounding sphere is far below a pixel; JSON stays short.
    auto round_to = [](double x, double q) { return std::round(x / q) * q; };
    json positions = json::array(), triangles = json::array(), values = json::array();
    for (const auto& p : s->mesh->positions)
      for (int k = 0; k < 3; ++k) positions.push_back(round_to(p[k], 1e-5));
    for (const auto& t : s->mesh->triangles)
      for (int v : t) triangles.push_back(v);
    double lo = INFINITY, hi = -INFINITY;
    for (float v : s->log10_cov) {
      if (std::isnan(v)) {
        values.push_back(nullptr);
        continue;
      }
      values.push_back(round_to(v, 1e-4));
      lo = std::min(lo, static_cast<double>(v));
      hi = std::max(hi, static_cast<double>(v));
    }
    send_json(c.res,
              {{"scan", info.id},
               {"index", s->index},
               {"views_done", info.views_done},
               {"parameters", s->parameters},
               {"positions", positions},
               {"triangles", triangles},
               {"rank", s->rank},
               {"log10_cov", values},
               {"log10_cov_range", std::isfinite(lo) ? json{round_to(lo, 1e-4), round_to(hi, 1e-4)} : json(nullptr)}});
  }

  // The dashboard: one page and its script and style, all from goniod itself.
  static void page_content(Call& c, const char* body, const char* type) {
    c.res.set_header(
        "Content-Security-Policy",
        "default-src 'self'; img-src 'self' data:; style-src 'self'; script-src 'self'; frame-ancestors 'none'");
    c.res.set_header("X-Content-Type-Options", "nosniff");
    c.res.set_header("Cache-Control", "no-cache");
    c.res.set_content(body, type);
  }
  void page(Call& c) { page_content(c, dashboard::kIndexHtml, "text/html; charset=utf-8"); }
  void script(Call& c) { page_content(c, dashboard::kDashboardJs, "text/javascript; charset=utf-8"); }
  void style(Call& c) { page_content(c, dashboard::kDashboardCss, "text/css; charset=utf-8"); }

  json snapshot(bool gap) {
    json all = json::array();
    for (const auto& s : engine.scans()) all.push_back(to_json(s));
    return {{"scans", all}, {"gap", gap}};
  }

  void events(Call& c) {
    std::uint64_t cursor = 0;
    bool fresh = true;
    std::string last = c.req.get_header_value("Last-Event-ID");
    if (last.empty() && c.req.has_param("last_event_id")) last = c.req.get_param_value("last_event_id");
    if (!last.empty()) {
      const auto [p, ec] = std::from_chars(last.data(), last.data() + last.size(), cursor);
      if (ec != std::errc() || p != last.data() + last.size())
        throw HttpError(400, "bad_request", "Last-Event-ID: '" + last + "' is not an event id");
      fresh = false;
    }
    const int max = options.config.max_event_clients;
    if (streams.fetch_add(1) >= max) {
      --streams;
      throw HttpError(503, "too_many_streams",
                      "goniod serves at most " + std::to_string(max) + " event streams at once");
    }
    struct Stream {
      std::uint64_t cursor;
      bool snapshot;
    };
    auto st = std::make_shared<Stream>(Stream{cursor, fresh});
    c.res.set_header("Cache-Control", "no-store");
    c.res.set_chunked_content_provider(
        "text/event-stream",
        [this, st](std::size_t, httplib::DataSink& sink) {
          std::string out;
          if (st->snapshot) {
            st->snapshot = false;
            st->cursor = bus.last_id();  // before the snapshot is taken: what follows it is not lost
            out = sse({st->cursor, "snapshot", snapshot(false)});
          } else {
            EventBus::Batch b = bus.wait_after(st->cursor, kKeepAlive);
            if (b.closed) {
              sink.done();
              return true;
            }
            if (b.gap) {  // the client missed more than the window holds: the state as it is now
              st->cursor = bus.last_id();
              out = sse({st->cursor, "snapshot", snapshot(true)});
            } else {
              for (const auto& e : b.events) {
                out += sse(e);
                st->cursor = e.id;
              }
            }
            if (out.empty()) out = ": keep-alive\n\n";
          }
          return sink.write(out.data(), out.size());  // false: the client has gone
        },
        [this](bool) { --streams; });
  }
};

const std::vector<ApiServer::Impl::Def>& ApiServer::Impl::table() {
  using I = Impl;
  constexpr Role observer = Role::observer, operator_ = Role::operator_, admin = Role::admin;
  static const std::vector<Def> t = {
      {"GET", "/", observer, &I::page},
      {"GET", "/dashboard.js", observer, &I::script},
      {"GET", "/dashboard.css", observer, &I::style},
      {"GET", "/v1/status", observer, &I::status},
      {"GET", "/v1/openapi.json", observer, &I::document},
      {"GET", "/v1/events", observer, &I::events},
      {"POST", "/v1/rig/home", operator_, &I::home},
      {"POST", "/v1/rig/jog", operator_, &I::jog},
      {"POST", "/v1/rig/move", operator_, &I::move},
      {"POST", "/v1/rig/capture", operator_, &I::capture},
      {"POST", "/v1/rig/estop", observer, &I::estop},
      {"POST", "/v1/rig/clear", operator_, &I::clear},
      {"POST", "/v1/scans", operator_, &I::create},
      {"GET", "/v1/scans", observer, &I::list},
      {"GET", "/v1/scans/{id}", observer, &I::show},
      {"DELETE", "/v1/scans/{id}", admin, &I::remove},
      {"POST", "/v1/scans/{id}/validate", operator_, &I::validate},
      {"POST", "/v1/scans/{id}/start", operator_, &I::transition<&gdm::ScanEngine::start>},
      {"POST", "/v1/scans/{id}/pause", operator_, &I::transition<&gdm::ScanEngine::pause>},
      {"POST", "/v1/scans/{id}/resume", operator_, &I::transition<&gdm::ScanEngine::resume>},
      {"POST", "/v1/scans/{id}/abort", operator_, &I::transition<&gdm::ScanEngine::abort>},
      {"GET", "/v1/scans/{id}/views", observer, &I::views},
      {"GET", "/v1/scans/{id}/surface", observer, &I::surface},
      {"GET", "/v1/scans/{id}/views/{n}/frame.png", observer, &I::frame_png},
      {"GET", "/v1/scans/{id}/views/{n}/frame.exr", observer, &I::frame_exr},
      {"GET", "/v1/scans/{id}/maps/uncertainty.png", observer, &I::uncertainty_map},
      {"GET", "/v1/scans/{id}/maps/rank.png", observer, &I::rank_map},
      {"GET", "/v1/scans/{id}/fit/{file}", observer, &I::fit_result},
      {"GET", "/v1/audit", admin, &I::audit},
  };
  return t;
}

namespace {

// A Unix socket path free to bind: a stale socket (nothing answers on it) is removed; a live
// one, or anything that is not a socket, is refused.
void claim_socket(const fs::path& path) {
  sockaddr_un addr{};
  if (path.string().size() >= sizeof addr.sun_path)
    throw ApiError("the API socket path '" + path.string() + "' is longer than " +
                   std::to_string(sizeof addr.sun_path - 1) + " characters: set [api] socket to a shorter one");
  struct stat st {};
  if (lstat(path.c_str(), &st) != 0) return;
  if (!S_ISSOCK(st.st_mode)) throw ApiError("the API socket path '" + path.string() + "' exists and is not a socket");
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) throw ApiError(std::string("socket: ") + std::strerror(errno));
  addr.sun_family = AF_UNIX;
  std::strncpy(addr.sun_path, path.c_str(), sizeof addr.sun_path - 1);
  const bool live = ::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0;
  ::close(fd);
  if (live) throw ApiError("another goniod serves the API socket '" + path.string() + "'");
  if (::unlink(path.c_str()) != 0)
    throw ApiError("cannot remove the stale socket '" + path.string() + "': " + std::strerror(errno));
}

}  // namespace

ApiServer::ApiServer(gdm::ScanEngine& engine, EventBus& bus, ServerOptions options)
    : impl_(std::make_unique<Impl>(engine, bus, std::move(options))) {
  Impl& m = *impl_;
  const auto& c = m.options.config;
  m.remove_orphaned_uploads();
  const double now_s = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  if (const int n = engine.journal().audit_prune(now_s - c.audit_days * 86400.0))
    m.log->info("removed {} audit entries older than {} days ([api] audit_days)", n, c.audit_days);
  if (const int n = engine.journal().audit_interrupted("interrupted: goniod stopped before the call ended"))
    m.log->warn("{} call(s) in the audit trail never ended: goniod stopped while they ran", n);
  if (m.options.tcp) {
    if (m.options.tokens.empty()) throw ApiError("the API over TCP needs a token");
    std::set<std::string> names, secrets;
    for (const auto& t : m.options.tokens) {
      if (t.secret.size() < 32) throw ApiError("the API token '" + t.name + "' is shorter than 32 characters");
      if (!names.insert(t.name).second) throw ApiError("two API tokens are named '" + t.name + "'");
      if (!secrets.insert(t.secret).second) throw ApiError("two API tokens share a secret");
    }
    auto l = std::make_unique<Impl::Listener>(c);
    l->tcp = true;
    m.configure(l->http, true);
    if (m.options.tls_cert.empty() && !gdm::is_loopback(c.bind))
      m.log->warn("the API on {} is plain HTTP (insecure_plaintext): tokens and frames cross the network unencrypted",
                  c.bind);
    if (!m.options.tls_cert.empty() || !m.options.tls_key.empty()) {
      check_tls_files(m.options.tls_cert, m.options.tls_key);
      try {
        l->http.use_tls(std::make_shared<TlsContext>(m.options.tls_cert, m.options.tls_key));
      } catch (const std::runtime_error& e) {
        throw ApiError(e.what());
      }
    }
    if (c.port == 0) {
      m.port = l->http.bind_to_any_port(c.bind);
      if (m.port <= 0) throw ApiError("cannot listen on " + c.bind + " (any port): " + std::strerror(errno));
    } else {
      if (!l->http.bind_to_port(c.bind, c.port))
        throw ApiError("cannot listen on " + c.bind + ":" + std::to_string(c.port) + ": " + std::strerror(errno) +
                       " (another goniod? set [api] port)");
      m.port = c.port;
    }
    l->http.widen_backlog();
    m.listeners.push_back(std::move(l));
  }
  if (!m.options.socket.empty()) {
    claim_socket(m.options.socket);
    auto l = std::make_unique<Impl::Listener>(c);
    m.configure(l->http, false);
    l->http.set_address_family(AF_UNIX);
    if (!l->http.bind_to_port(m.options.socket.string(), 80))
      throw ApiError("cannot listen on the socket '" + m.options.socket.string() + "': " + std::strerror(errno));
    l->http.widen_backlog();
    // Before anything listens on it: no connection is taken under a wider mode.
    if (::chmod(m.options.socket.c_str(), 0660) != 0)
      throw ApiError("cannot set the mode of '" + m.options.socket.string() + "': " + std::strerror(errno));
    m.listeners.push_back(std::move(l));
  }
  m.deferred_writer = std::thread([&m] {
    while (auto job = m.deferred.pop()) (*job)();
  });
  for (auto& l : m.listeners) {
    Impl::Listener* raw = l.get();
    l->thread = std::thread([raw, this] {
      if (!raw->http.listen_after_bind() && !impl_->stopped) impl_->log->error("the API listener ended unexpectedly");
    });
  }
  if (m.port) m.log->info("API on {}://{}:{}", m.options.tls_cert.empty() ? "http" : "https", c.bind, m.port);
  if (!m.options.socket.empty()) m.log->info("API on the socket {}", m.options.socket.string());
}

ApiServer::~ApiServer() {
  stop();
}

void ApiServer::stop() {
  Impl& m = *impl_;
  if (m.stopped.exchange(true)) return;
  m.bus.close();
  for (auto& l : m.listeners) l->http.halt();
  for (auto& l : m.listeners)
    if (l->thread.joinable()) l->thread.join();
  m.deferred.close();  // what is queued is still written
  if (m.deferred_writer.joinable()) m.deferred_writer.join();
  if (!m.options.socket.empty()) ::unlink(m.options.socket.c_str());
}

int ApiServer::port() const {
  return impl_->port;
}

ApiServer::Load ApiServer::load(bool tcp) const {
  for (const auto& l : impl_->listeners)
    if (l->tcp == tcp) {
      const GuardedServer::Counts c = l->http.counts();
      return {c.open, c.busy, c.refused, c.head_timeouts, c.slow_bodies, c.abandoned, c.failed_handshakes};
    }
  return {};
}
const fs::path& ApiServer::socket() const {
  return impl_->options.socket;
}

const std::vector<ApiServer::Route>& ApiServer::routes() {
  static const std::vector<Route> r = [] {
    std::vector<Route> out;
    for (const auto& d : Impl::table()) out.push_back({d.method, d.path, d.role});
    return out;
  }();
  return r;
}

const std::string& ApiServer::openapi() {
  static const std::string doc = kOpenApiDocument;
  return doc;
}

std::string load_or_create_token(const fs::path& file) {
  struct stat st {};
  if (::stat(file.c_str(), &st) == 0) {
    if (!S_ISREG(st.st_mode)) throw ApiError("the API token file '" + file.string() + "' is not a file");
    if (st.st_mode & 077)
      throw ApiError("the API token file '" + file.string() + "' may be read by others: chmod 600 it");
    std::ifstream in(file);
    std::string token;
    std::getline(in, token);
    if (!in && !in.eof()) throw ApiError("cannot read the API token file '" + file.string() + "'");
    if (token.size() < 32 || token.find_first_of(" \t\r") != std::string::npos)
      throw ApiError("the API token file '" + file.string() +
                     "' holds no token (one line of at least 32 characters, no spaces)");
    return token;
  }
  if (errno != ENOENT)
    throw ApiError("cannot read the API token file '" + file.string() + "': " + std::strerror(errno));
  const std::string token = random_hex(32);
  std::error_code ec;
  fs::create_directories(file.parent_path(), ec);
  const int fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
  if (fd < 0) throw ApiError("cannot make the API token file '" + file.string() + "': " + std::strerror(errno));
  const std::string line = token + "\n";
  const bool ok = ::write(fd, line.data(), line.size()) == static_cast<ssize_t>(line.size()) && ::fsync(fd) == 0;
  ::close(fd);
  if (!ok) throw ApiError("cannot write the API token file '" + file.string() + "'");
  base::logger("api")->info("made the API token file {}", file.string());
  return token;
}

std::vector<ApiToken> configured_tokens(const daemon::ApiConfig& c, const fs::path& state_dir, std::string& described) {
  std::vector<ApiToken> tokens;
  described.clear();
  if (!c.tokens_file.empty()) {
    tokens = load_tokens(c.tokens_file);
    described = "tokens in " + c.tokens_file.string();
  }
  if (c.tokens_file.empty() || !c.token_file.empty()) {
    const fs::path file = !c.token_file.empty() ? c.token_file : default_token_file(state_dir);
    ApiToken t = legacy_token(load_or_create_token(file));
    if (std::any_of(tokens.begin(), tokens.end(), [&](const ApiToken& o) { return o.name == t.name; }))
      throw ApiError("the tokens file '" + c.tokens_file.string() + "' names a token '" + t.name +
                     "', the name of the API token file's: the audit could not tell them apart");
    if (find_token(tokens, t.secret))
      throw ApiError("the API token file '" + file.string() + "' holds a secret that the tokens file '" +
                     c.tokens_file.string() + "' gives too");
    tokens.push_back(std::move(t));
    described += (described.empty() ? "token in " : ", token in ") + file.string();
  }
  return tokens;
}

void check_tls_files(const fs::path& cert, const fs::path& key) {
  if (cert.empty() || key.empty())
    throw ApiError("[api] tls_cert and tls_key go together: give both (PEM files) or neither");
  for (const auto& [file, what] : {std::pair{cert, "tls_cert"}, std::pair{key, "tls_key"}}) {
    struct stat st {};
    if (::stat(file.c_str(), &st) != 0)
      throw ApiError(std::string("[api] ") + what + " '" + file.string() + "': " + std::strerror(errno));
    if (!S_ISREG(st.st_mode)) throw ApiError(std::string("[api] ") + what + " '" + file.string() + "' is not a file");
    if (::access(file.c_str(), R_OK) != 0)
      throw ApiError(std::string("[api] ") + what + " '" + file.string() +
                     "' cannot be read by goniod: " + std::strerror(errno));
  }
  check_secret_file(key, "[api] tls_key");
}

fs::path default_socket(const fs::path& state_dir) {
  // systemd lists several runtime directories with ':' between them; goniod's is the first.
  if (const char* r = std::getenv("RUNTIME_DIRECTORY"); r && *r)
    return fs::path(std::string(r).substr(0, std::string(r).find(':'))) / "goniod.sock";
  return state_dir / "goniod.sock";
}

fs::path default_token_file(const fs::path& state_dir) {
  return state_dir / "api-token";
}

}  // namespace gonio::api
