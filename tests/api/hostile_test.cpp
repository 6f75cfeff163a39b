// Generated malformed and hostile requests against goniod's API on loopback, from raw sockets so
// that broken HTTP reaches it too: bad and deep JSON, huge and lying bodies, wrong types, extreme
// numbers, traversal in mesh and file paths, unknown routes and methods, missing and wrong
// tokens, clients that stall or go away mid-request. Seeded; GONIO_API_HOSTILE_REQUESTS sets
// how many (default 3000; docs/api.md runs 100000);
// GONIO_API_HOSTILE_SLOW=1 prints each request that took over 0.2 s.
//
// Afterwards goniod answers a well-behaved client, every reply was a status the API gives with
// the JSON error form, and no motion target outside an axis's soft limits reached the wire
// (gonio-sim's log of received targets).

#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdlib>
#include <map>
#include <random>

#include "api_harness.h"
#include "gonio/device/rig_config.h"

namespace gonio::api::test {
namespace {

using nlohmann::json;

int connect_loopback(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  // Reset on close: 10^5 connections leave no TIME_WAIT behind to exhaust the ephemeral ports.
  linger l{1, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_LINGER, &l, sizeof l);
  timeval t{30, 0};  // bounds a read should goniod never answer
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &t, sizeof t);
  return fd;
}

struct Raw {
  int status = 0;  // 0: the connection closed without a reply
  std::string body;
};

// Sends `bytes` and reads one reply (Connection: close) until goniod closes the connection. No
// half-close: httplib takes a peer that has shut its side down for gone, and answers nothing.
Raw exchange(int port, const std::string& bytes, bool stall = false) {
  Raw r;
  const int fd = connect_loopback(port);
  if (fd < 0) return {-1, "connect failed"};
  std::size_t sent = 0;
  while (sent < bytes.size()) {
    const ssize_t n = ::send(fd, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) break;  // goniod refused the rest (a body over the limit): read its reply
    sent += static_cast<std::size_t>(n);
  }
  if (stall) {  // goes away mid-request
    ::close(fd);
    return r;
  }
  // Reads one reply: its head, then Content-Length bytes (a connection goniod keeps alive after
  // a request it could not read is not waited on to close).
  std::string in;
  char buf[8192];
  std::size_t want = std::string::npos;
  for (ssize_t n; in.size() < want && (n = ::recv(fd, buf, sizeof buf, 0)) > 0;) {
    in.append(buf, static_cast<std::size_t>(n));
    const auto b = in.find("\r\n\r\n");
    if (want == std::string::npos && b != std::string::npos) {
      const auto at = in.find("Content-Length: ");
      const bool head = bytes.rfind("HEAD ", 0) == 0;
      if (at < b) want = b + 4 + (head ? 0 : std::strtoull(in.c_str() + at + 16, nullptr, 10));
    }
  }
  ::close(fd);
  if (in.rfind("HTTP/1.1 ", 0) == 0) r.status = std::atoi(in.c_str() + 9);
  if (const auto b = in.find("\r\n\r\n"); b != std::string::npos)
    r.body = in.substr(b + 4, want == std::string::npos ? std::string::npos : want - b - 4);
  return r;
}

class Generator {
 public:
  explicit Generator(std::uint64_t seed) : rng_(seed) {}

  int pick(int n) { return std::uniform_int_distribution<int>(0, n - 1)(rng_); }
  template <class T>
  const T& one(const std::vector<T>& v) {
    return v[static_cast<std::size_t>(pick(static_cast<int>(v.size())))];
  }

  std::string number() {
    static const std::vector<std::string> odd = {
        "1e308", "-1e308", "1e400", "-0", "NaN", "Infinity",  "0x10", "1.5.2",    "99999999999999999999999",
        "\"5\"", "null",   "true",  "[]", "{}",  "-360.0001", "360",  "4.9e-324", "1e-400"};
    if (pick(2)) return one(odd);
    return std::to_string(std::uniform_real_distribution<double>(-400, 400)(rng_));
  }
  std::string garbage(std::size_t n) {
    std::string s;
    for (std::size_t i = 0; i < n; ++i) s += static_cast<char>(pick(256));
    return s;
  }
  std::string vec() {
    switch (pick(4)) {
      case 0:
        return "[" + number() + ", " + number() + ", " + number() + "]";
      case 1:
        return "[" + number() + "]";
      case 2:
        return number();
      default:
        return "[0, 0, 0]";
    }
  }
  std::string json_body() {
    switch (pick(9)) {
      case 8:
        return R"({"axis": "turntable", "degrees": )" + std::to_string(pick(11) - 5) + "}";  // a jog that moves
      case 0:
        return R"({"axis": ")" +
               one(std::vector<std::string>{"turntable", "camera_arm", "light_turn", "light_arm", "x", ""}) +
               R"(", "degrees": )" + number() + "}";
      case 1:
        return R"({"camera": )" + vec() + R"(, "light": )" + vec() + "}";
      case 2:
        return R"({"hdr_frames": )" + number() + R"(, "exposure_ms": )" + number() + "}";
      case 3:
        return std::string(static_cast<std::size_t>(pick(200)), '[');
      case 4:
        return "{\"axis\": \"turntable\", \"degrees\": 1";  // cut short
      case 5:
        return garbage(static_cast<std::size_t>(pick(300)));
      case 6:
        return R"({"axis": {"$ne": 1}, "degrees": [1]})";
      case 7:
        return "{\"a\": \"\\ud800\"}";
      default:
        return "";
    }
  }
  std::string toml_body() {
    static const std::vector<std::string> meshes = {
        "../../../../etc/passwd", "/etc/shadow", "/proc/self/mem", "..",          "",
        "meshes/../../x.obj",     "torus",       "sphere",         "C:\\\\x.obj", "\\u0000"};
    switch (pick(6)) {
      case 0:
        return "[object]\nmesh = \"" + one(meshes) + "\"\n";
      case 1:
        return "[object]\nmesh = \"torus\"\n[budget]\nviews = " + number() + "\n";
      case 2:
        return "[object]\nmesh = \"torus\"\n[planner]\nstrategy = \"views\"\n[[view]]\ncamera = " + vec() +
               "\nlight = " + vec() + "\n";
      case 3:
        return garbage(static_cast<std::size_t>(pick(400)));
      case 4:
        return std::string(static_cast<std::size_t>(pick(300)), '[') + "x";
      default:
        return "[object]\nmesh = \"torus\"\nradius_mm = " + number() + "\n[capture]\nhdr_frames = " + number() + "\n";
    }
  }
  std::string path() {
    static const std::vector<std::string> ids = {"scan-0001",           "scan-9999", "..",  "%2e%2e",
                                                 "..%2f..%2fetc",       "%00",       "a b", std::string(300, 'x'),
                                                 "scan-0001%2f..%2f..", "*"};
    static const std::vector<std::string> tails = {"",
                                                   "/validate",
                                                   "/start",
                                                   "/pause",
                                                   "/resume",
                                                   "/abort",
                                                   "/views",
                                                   "/views/0/frame.png",
                                                   "/views/-1/frame.exr",
                                                   "/views/99999999999/frame.png",
                                                   "/views/..%2f..%2f..%2fjournal.sqlite/frame.png",
                                                   "/views/0/../../scan.toml",
                                                   "/maps/rank.png"};
    switch (pick(5)) {
      case 0:
        return one(std::vector<std::string>{"/v1/rig/home", "/v1/rig/jog", "/v1/rig/move", "/v1/rig/capture",
                                            "/v1/rig/clear", "/v1/rig/estop"});
      case 1:
        return "/v1/scans/" + one(ids) + one(tails);
      case 2:
        return one(std::vector<std::string>{"/v1/status", "/v1/scans", "/v1/openapi.json", "/", "/v2/status",
                                            "/v1/status/../../etc/passwd", "//v1//scans", "/v1/scans?x=%ff"});
      case 3:
        return "/" + garbage(static_cast<std::size_t>(pick(20)));
      default:
        return "/v1/" + std::string(static_cast<std::size_t>(pick(10000)), 'a');
    }
  }

  // One request: the bytes, and whether the client goes away mid-request.
  std::pair<std::string, bool> request(const std::string& token) {
    if (pick(25) == 0) {  // well-formed motion with the token, often beyond a soft limit
      static const std::vector<std::string> axes = {"turntable", "camera_arm", "light_turn", "light_arm"};
      const std::string body =
          pick(2) ? R"({"axis": ")" + one(axes) + R"(", "degrees": )" + std::to_string(pick(401) - 200) + "}"
                  : R"({"camera": )" + vec() + R"(, "light": )" + vec() + "}";
      const std::string route = body.find("axis") != std::string::npos ? "/v1/rig/jog" : "/v1/rig/move";
      return {"POST " + route + " HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer " + token +
                  "\r\nContent-Length: " + std::to_string(body.size()) + "\r\nConnection: close\r\n\r\n" + body,
              false};
    }
    const std::string method = one(
        std::vector<std::string>{"GET", "POST", "POST", "POST", "DELETE", "PUT", "OPTIONS", "HEAD", "BREW", "get", ""});
    std::string p = path();
    const bool scan_create = method == "POST" && pick(3) == 0;
    if (scan_create) p = "/v1/scans";
    // Starting or resuming a scan is a legitimate call, not a hostile one: only without the token.
    const bool lifecycle = p.find("/start") != std::string::npos || p.find("/resume") != std::string::npos;
    std::string auth;
    switch (pick(4)) {
      case 0:
        break;
      case 1:
        auth = "Authorization: Bearer wrong\r\n";
        break;
      case 2:
        auth = "Authorization: " + garbage(8) + "\r\n";
        break;
      default:
        if (!lifecycle) auth = "Authorization: Bearer " + token + "\r\n";
    }
    std::string body = scan_create ? toml_body() : json_body();
    std::string length = std::to_string(body.size());
    switch (pick(12)) {
      case 0:
        length = "999999999999";
        break;  // a body that lies about its length
      case 1:
        length = "-5";
        break;
      case 2:
        body = std::string(70 * 1024, 'x');
        length = std::to_string(body.size());
        break;  // over the limit
      case 3:
        length = "abc";
        break;
      default:
        break;
    }
    std::string head = method + " " + p + " HTTP/1.1\r\nHost: 127.0.0.1\r\n" + auth;
    if (pick(8) == 0) head += "Last-Event-ID: " + number() + "\r\n";
    if (pick(10) == 0) head += "Transfer-Encoding: chunked\r\n";
    if (pick(20) == 0) head += "X-Long: " + std::string(10000, 'h') + "\r\n";
    std::string bytes = head + "Content-Length: " + length + "\r\nConnection: close\r\n\r\n" + body;
    if (pick(30) == 0) bytes = garbage(static_cast<std::size_t>(pick(500)));
    const bool stall = pick(20) == 0;
    if (stall) bytes.resize(static_cast<std::size_t>(pick(static_cast<int>(bytes.size()) + 1)));
    return {bytes, stall};
  }

 private:
  std::mt19937_64 rng_;
};

// An event stream request with a valid Last-Event-ID would stream forever; the generator sends
// only invalid ones, and GET /v1/events otherwise never (its path is not generated).
TEST(ApiHostile, GeneratedRequestsLeaveItAnsweringWithinSoftLimits) {
  REQUIRE_GL();
  int total = 3000;
  if (const char* n = std::getenv("GONIO_API_HOSTILE_REQUESTS")) total = std::max(1, std::atoi(n));
  gdm::ApiConfig config = Harness::small_config();
  // Each client that sends too little holds a thread until this passes: short, for the loop's sake.
  config.timeout_s = 0.25;
  config.threads = 12;
  Harness h(config);
  {  // a scan to aim at, as scan-0001, and a homed rig: the motion that gets through moves
    Client c(h.tcp());
    ASSERT_EQ(c.post("/v1/scans", planned_spec(2), "application/toml").status, 201);
    ASSERT_EQ(c.post("/v1/rig/home").status, 200);
  }
  // Two clients that stall mid-request for the whole run: each holds one thread until the read
  // timeout drops it.
  const int stalled[2] = {connect_loopback(h.server->port()), connect_loopback(h.server->port())};
  for (int fd : stalled) ASSERT_GE(fd, 0);
  for (int fd : stalled)
    ASSERT_GT(::send(fd, "POST /v1/rig/jog HTTP/1.1\r\nHost: x\r\nContent-Le", 46, MSG_NOSIGNAL), 0);

  constexpr int kThreads = 8;
  std::mutex m;
  std::map<int, int> statuses;
  std::vector<std::string> bad_replies;
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t)
    threads.emplace_back([&, t] {
      Generator g(0x9e3779b97f4a7c15ull * static_cast<std::uint64_t>(t + 1));
      std::map<int, int> mine;
      std::vector<std::string> bad;
      for (int k = t; k < total; k += kThreads) {
        const auto [bytes, stall] = g.request(kToken);
        const auto q0 = std::chrono::steady_clock::now();
        const Raw r = exchange(h.server->port(), bytes, stall);
        if (std::getenv("GONIO_API_HOSTILE_SLOW") &&
            std::chrono::steady_clock::now() - q0 > std::chrono::milliseconds(200)) {
          std::lock_guard lock(m);
          std::cout << "slow " << r.status << ": " << bytes.substr(0, 160) << "\n";
        }
        if (stall) continue;
        ++mine[r.status];
        // Every reply with a body that is an error is the JSON error form.
        if (r.status >= 400 && !r.body.empty()) {
          const json j = json::parse(r.body, nullptr, false);
          if (!j.is_object() || !j.contains("error") || !j["error"].contains("code"))
            bad.push_back(std::to_string(r.status) + " " + r.body.substr(0, 200));
        }
        if (r.status >= 500 && r.status != 503) bad.push_back(std::to_string(r.status) + " " + r.body.substr(0, 200));
      }
      std::lock_guard lock(m);
      for (auto [s, n] : mine) statuses[s] += n;
      bad_replies.insert(bad_replies.end(), bad.begin(), bad.end());
    });
  for (auto& t : threads) t.join();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::cout << "[ figures  ] " << total << " hostile requests in " << seconds << " s; statuses:";
  for (auto [s, n] : statuses) std::cout << " " << s << "x" << n;
  std::cout << "\n";
  for (const auto& b : bad_replies) ADD_FAILURE() << "unexpected reply: " << b;
  EXPECT_GT(statuses[400] + statuses[401] + statuses[404], total / 4);

  // The stalled clients were dropped (their read timeout passed long ago, or passes now): goniod
  // closes the connection, after at most an error reply.
  for (int fd : stalled) {
    std::string in;
    char buf[4096];
    ssize_t n;
    while ((n = ::recv(fd, buf, sizeof buf, 0)) > 0) in.append(buf, static_cast<std::size_t>(n));
    EXPECT_EQ(n, 0) << "a stalled client still holds its connection (no close within 30 s)";
    EXPECT_TRUE(in.empty() || in.rfind("HTTP/1.1 4", 0) == 0) << in;
    ::close(fd);
  }

  // A well-behaved client is answered, over TCP and the socket.
  Client c(h.tcp());
  Reply r = c.get("/v1/status");
  EXPECT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(r.json()["daemon"]["name"], "goniod");
  EXPECT_EQ(Client(h.unix_socket()).get("/v1/scans").status, 200);
  EXPECT_EQ(c.post("/v1/rig/clear").status, 200);
  r = c.post("/v1/rig/home");
  EXPECT_EQ(r.status, 200) << r.body;

  // No target outside a soft limit reached the wire.
  const drivers::RigConfig& rig = h.sim.rig();
  const auto targets = h.sim.server().received_targets();
  int checked = 0;
  for (const auto& t : targets)
    for (const auto& a : rig.axes)
      if (a.unit == t.unit) {
        const double radians = static_cast<double>(t.counts) / a.counts_per_radian;
        const double slack = 1.0 / a.counts_per_radian;  // one count of rounding
        EXPECT_GE(radians, a.soft_min - slack) << a.name;
        EXPECT_LE(radians, a.soft_max + slack) << a.name;
        ++checked;
      }
  EXPECT_EQ(checked, static_cast<int>(targets.size()));
  std::cout << "[ figures  ] " << targets.size() << " motion targets reached the wire, all inside the soft limits\n";
}

}  // namespace
}  // namespace gonio::api::test
