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
#include <numbers>
#include <set>
#include <sstream>
#include <thread>

#include <httplib.h>

#include "connections.h"
#include "gonio_dashboard.h"

#include "gonio/base/input.h"
#include "gonio/base/log.h"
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

// In time independent of where the strings differ (a token's length is no secret).
bool constant_time_equal(const std::string& a, const std::string& b) {
  if (a.size() != b.size() || b.empty()) return false;
  unsigned char diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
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

// n random bytes from /dev/urandom as 2n hex digits.
std::string random_hex(std::size_t n) {
  std::vector<unsigned char> random(n);
  std::ifstream urandom("/dev/urandom", std::ios::binary);
  if (!urandom.read(reinterpret_cast<char*>(random.data()), static_cast<std::streamsize>(n)))
    throw ApiError("cannot read /dev/urandom");
  std::string out;
  for (unsigned char b : random) {
    static const char* hex = "0123456789abcdef";
    out += hex[b >> 4];
    out += hex[b & 15];
  }
  return out;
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
    bool mutating;
    Handler handler;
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
      if (tcp && found->mutating) authorise(req, res);
      if (req.body.size() > options.config.max_body_bytes &&
          !(req.is_multipart_form_data() && found->handler == &Impl::create))
        throw HttpError(413, "body_too_large",
                        "the request body is over the size limit ([api] max_body_bytes, " +
                            std::to_string(options.config.max_body_bytes) + " bytes)");
      Call call{req, res, params};
      (this->*found->handler)(call);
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
    log->debug("{} {} {} {}", tcp ? "tcp" : "unix", req.method, req.path, res.status);
  }

  void authorise(const httplib::Request& req, httplib::Response& res) const {
    const std::string h = req.get_header_value("Authorization");
    if (h.empty()) {
      res.set_header("WWW-Authenticate", "Bearer");
      throw HttpError(
          401, "unauthorized",
          "this call needs the header 'Authorization: Bearer <token>' (the token is in the api token file)");
    }
    const std::string prefix = "Bearer ";
    if (h.rfind(prefix, 0) != 0 || !constant_time_equal(h.substr(prefix.size()), options.token)) {
      res.set_header("WWW-Authenticate", "Bearer error=\"invalid_token\"");
      throw HttpError(401, "unauthorized", "the bearer token is wrong");
    }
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
        {"svbrdf.exr", "image/x-exr"}, {"diffuse.png", "image/png"},        {"object.obj", "model/obj"},
        {"object.mtl", "model/mtl"},   {"report.json", "application/json"}, {"report.png", "image/png"}};
    for (const auto& [name, type] : files)
      if (c.params[1] == name) return c.res.set_content(read_whole(fit_file(c, name)), type);
    throw HttpError(404, "no_file",
                    "no fitted result '" + c.params[1] +
                        "' (svbrdf.exr, diffuse.png, object.obj, object.mtl, report.json, report.png)");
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
  static const std::vector<Def> t = {
      {"GET", "/", false, &I::page},
      {"GET", "/dashboard.js", false, &I::script},
      {"GET", "/dashboard.css", false, &I::style},
      {"GET", "/v1/status", false, &I::status},
      {"GET", "/v1/openapi.json", false, &I::document},
      {"GET", "/v1/events", false, &I::events},
      {"POST", "/v1/rig/home", true, &I::home},
      {"POST", "/v1/rig/jog", true, &I::jog},
      {"POST", "/v1/rig/move", true, &I::move},
      {"POST", "/v1/rig/capture", true, &I::capture},
      {"POST", "/v1/rig/estop", true, &I::estop},
      {"POST", "/v1/rig/clear", true, &I::clear},
      {"POST", "/v1/scans", true, &I::create},
      {"GET", "/v1/scans", false, &I::list},
      {"GET", "/v1/scans/{id}", false, &I::show},
      {"DELETE", "/v1/scans/{id}", true, &I::remove},
      {"POST", "/v1/scans/{id}/validate", true, &I::validate},
      {"POST", "/v1/scans/{id}/start", true, &I::transition<&gdm::ScanEngine::start>},
      {"POST", "/v1/scans/{id}/pause", true, &I::transition<&gdm::ScanEngine::pause>},
      {"POST", "/v1/scans/{id}/resume", true, &I::transition<&gdm::ScanEngine::resume>},
      {"POST", "/v1/scans/{id}/abort", true, &I::transition<&gdm::ScanEngine::abort>},
      {"GET", "/v1/scans/{id}/views", false, &I::views},
      {"GET", "/v1/scans/{id}/surface", false, &I::surface},
      {"GET", "/v1/scans/{id}/views/{n}/frame.png", false, &I::frame_png},
      {"GET", "/v1/scans/{id}/views/{n}/frame.exr", false, &I::frame_exr},
      {"GET", "/v1/scans/{id}/maps/uncertainty.png", false, &I::uncertainty_map},
      {"GET", "/v1/scans/{id}/maps/rank.png", false, &I::rank_map},
      {"GET", "/v1/scans/{id}/fit/{file}", false, &I::fit_result},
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
  if (m.options.tcp) {
    if (m.options.token.empty()) throw ApiError("the API over TCP needs a token");
    auto l = std::make_unique<Impl::Listener>(c);
    l->tcp = true;
    m.configure(l->http, true);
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
  for (auto& l : m.listeners) {
    Impl::Listener* raw = l.get();
    l->thread = std::thread([raw, this] {
      if (!raw->http.listen_after_bind() && !impl_->stopped) impl_->log->error("the API listener ended unexpectedly");
    });
  }
  if (m.port) m.log->info("API on http://{}:{}", c.bind, m.port);
  if (!m.options.socket.empty()) m.log->info("API on the socket {}", m.options.socket.string());
}

ApiServer::~ApiServer() {
  stop();
}

void ApiServer::stop() {
  Impl& m = *impl_;
  if (m.stopped.exchange(true)) return;
  m.bus.close();
  for (auto& l : m.listeners) l->http.stop();
  for (auto& l : m.listeners)
    if (l->thread.joinable()) l->thread.join();
  if (!m.options.socket.empty()) ::unlink(m.options.socket.c_str());
}

int ApiServer::port() const {
  return impl_->port;
}

ApiServer::Load ApiServer::load(bool tcp) const {
  for (const auto& l : impl_->listeners)
    if (l->tcp == tcp) {
      const GuardedServer::Counts c = l->http.counts();
      return {c.open, c.busy, c.refused, c.head_timeouts, c.slow_bodies, c.abandoned};
    }
  return {};
}
const fs::path& ApiServer::socket() const {
  return impl_->options.socket;
}

const std::vector<ApiServer::Route>& ApiServer::routes() {
  static const std::vector<Route> r = [] {
    std::vector<Route> out;
    for (const auto& d : Impl::table()) out.push_back({d.method, d.path, d.mutating});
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
