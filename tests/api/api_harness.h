#pragma once
// goniod's API as goniod serves it, in the test's process: the simulated rig (gonio-sim's Modbus
// server on loopback), a scan engine on it in a fresh state directory, the event bus, and the
// API server on an ephemeral loopback port and a Unix socket. Clients talk real HTTP to it.
//
// Synchronisation: a test waits on the event stream or on the gate, which holds the engine's
// processing thread inside on_view of one view until released; no sleep stands in for an event.

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>

#include <gtest/gtest.h>

#include "../temp_dir.h"
#include "gonio/api/client.h"
#include "gonio/api/event_bus.h"
#include "gonio/api/server.h"
#include "gonio/daemon/reconstruction.h"
#include "gonio/daemon/scan_engine.h"
#include "gonio/gpu/context.h"
#include "gonio/sim/in_process.h"

namespace gonio::api::test {

namespace fs = std::filesystem;
namespace gdm = gonio::daemon;

constexpr double kTimeScale = 40.0;  // simulated seconds per wall-clock second
constexpr auto kDeadline = std::chrono::seconds(60);
inline const std::string kToken = "test-token-0123456789abcdef0123456789abcdef";  // an operator's
inline const std::string kObserverToken = "observer-token-0123456789abcdef0123456789";
inline const std::string kAdminToken = "admin-token-0123456789abcdef0123456789abcd";
// One token of each role: "olive" observes, "oscar" operates, "ada" administers.
inline std::vector<ApiToken> test_tokens() {
  return {
      {"olive", Role::observer, kObserverToken}, {"oscar", Role::operator_, kToken}, {"ada", Role::admin, kAdminToken}};
}

inline bool Contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// Looks at `done` every `every` until it holds or kDeadline passes; whether it holds. For what
// no event announces (a server thread taking a worker, a state written again on a timer).
template <class Predicate>
bool poll_until(Predicate done, std::chrono::milliseconds every = std::chrono::milliseconds(1)) {
  const auto give_up = std::chrono::steady_clock::now() + kDeadline;
  while (!done()) {
    if (std::chrono::steady_clock::now() > give_up) return false;
    std::this_thread::sleep_for(every);
  }
  return true;
}

inline bool have_gl(std::string& why) {
  try {
    gpu::GlContext::create();
    return true;
  } catch (const gpu::GpuError& e) {
    why = e.what();
    return false;
  }
}
#define REQUIRE_GL()                                                        \
  do {                                                                      \
    std::string why_no_gl;                                                  \
    if (!::gonio::api::test::have_gl(why_no_gl)) GTEST_SKIP() << why_no_gl; \
  } while (0)

// A fresh folder, removed afterwards; a short name, for the Unix socket inside.
struct TempDir : gonio::test::TempDir {
  TempDir() : gonio::test::TempDir("gonio-api") {}
};

// Holds the processing thread once view `index` of any scan is committed, until released.
class Gate {
 public:
  void on_view(const gdm::ViewReport& r) {
    std::unique_lock lock(m_);
    if (r.index != index_ || open_) return;
    held_ = true;
    cv_.notify_all();
    cv_.wait(lock, [&] { return open_; });
    held_ = false;
  }
  void arm(int index) {
    std::lock_guard lock(m_);
    index_ = index;
    open_ = false;
  }
  bool wait_held() {
    std::unique_lock lock(m_);
    return cv_.wait_for(lock, kDeadline, [&] { return held_; });
  }
  void release() {
    std::lock_guard lock(m_);
    open_ = true;
    index_ = -1;
    cv_.notify_all();
  }

 private:
  std::mutex m_;
  std::condition_variable cv_;
  int index_ = -1;
  bool open_ = true, held_ = false;
};

constexpr int kFitAtlas = 32;

struct Harness {
  TempDir dir;
  Gate gate;
  gonio::sim::InProcessSim sim;
  EventBus bus;
  std::unique_ptr<gdm::ScanEngine> engine;
  std::unique_ptr<ApiServer> server;

  // state: the state directory; empty: dir/state.
  // tls: the listener's certificate and key (PEM); empty: plain HTTP.
  struct Tls {
    fs::path cert, key;
  };
  explicit Harness(gdm::ApiConfig config = small_config(), std::size_t window = 4096, fs::path state = {}, Tls tls = {})
      : sim(GONIO_SOURCE_DIR "/config/sim.toml", kTimeScale), bus(window) {
    if (state.empty()) state = dir.path / "state";
    gdm::EngineOptions o;
    o.state_dir = state;
    o.on_view = [this](const gdm::ViewReport& r) { gate.on_view(r); };
    publish_engine_events(bus, o);
    gdm::ReconstructionOptions fit;  // goniod's fit after each view, on a small atlas
    fit.atlas = kFitAtlas;
    o.processor = gdm::make_fit_processor(o.state_dir, fit);
    engine = std::make_unique<gdm::ScanEngine>(std::make_unique<rig::Rig>(sim.rig(), sim.devices()), std::move(o));
    ServerOptions s;
    s.config = std::move(config);
    s.config.port = 0;
    s.tokens = test_tokens();
    s.socket = dir.path / "goniod.sock";
    s.fit_atlas = kFitAtlas;
    s.uploads = state / "uploads";
    s.tls_cert = tls.cert;
    s.tls_key = tls.key;
    server = std::make_unique<ApiServer>(*engine, bus, s);
  }
  ~Harness() {
    gate.release();
    server.reset();
    engine.reset();
  }

  static gdm::ApiConfig small_config() {
    gdm::ApiConfig c;
    c.threads = 8;
    c.max_event_clients = 4;
    c.max_body_bytes = 64 * 1024;
    c.max_mesh_bytes = 1 << 20;
    c.timeout_s = 2.0;
    return c;
  }

  Endpoint tcp(const std::string& token = kToken) const {
    Endpoint e;
    e.port = server->port();
    e.token = token;
    return e;
  }
  Endpoint unix_socket() const {
    Endpoint e;
    e.socket = server->socket();
    return e;
  }
};

// What a process printed (stdout and stderr) and its exit code.
struct Outcome {
  int code = -1;
  std::string out;
};

// Runs gonioctl with `args`.
inline Outcome gonioctl(const std::string& args) {
  Outcome r;
  const std::string command = std::string(GONIOCTL_BINARY) + " " + args + " 2>&1";
  FILE* p = ::popen(command.c_str(), "r");
  if (!p) return r;
  char buf[4096];
  for (std::size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) r.out.append(buf, n);
  const int status = ::pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

// A small planned scan of the simulator's own object.
inline std::string planned_spec(int views) {
  std::ostringstream s;
  s << "name = \"api\"\n[object]\nmesh = \"torus\"\nradius_mm = 120\n[planner]\nstrategy = \"planner\"\nseed = 1\n"
       "atlas = 48\nsphere_points = 16\nrefine_evaluations = 12\n[budget]\nviews = "
    << views << "\n";
  return s.str();
}

// The error code and message of a reply, checking that it is the JSON error form.
inline std::pair<std::string, std::string> error_of(const Reply& r) {
  const nlohmann::json j = r.json();
  EXPECT_TRUE(j.is_object() && j.contains("error")) << r.status << " " << r.body;
  EXPECT_EQ(r.content_type, "application/json");
  if (!j.is_object() || !j.contains("error")) return {};
  return {j["error"].value("code", ""), j["error"].value("message", "")};
}

#define EXPECT_ERROR(reply, status_, code_, part)                                 \
  do {                                                                            \
    const Reply r_ = (reply);                                                     \
    EXPECT_EQ(r_.status, status_) << r_.body;                                     \
    const auto [c_, m_] = error_of(r_);                                           \
    EXPECT_EQ(c_, code_) << r_.body;                                              \
    EXPECT_TRUE(Contains(m_, part)) << "'" << m_ << "' lacks '" << (part) << "'"; \
  } while (0)

// Events of a stream, gathered on a thread of their own until `stop` says so.
struct Follower {
  std::mutex m;
  std::condition_variable cv;
  std::vector<SseEvent> events;
  std::atomic<bool> quit{false};
  std::thread thread;
  std::string failure;

  std::unique_ptr<Client> client;

  Follower(Endpoint e, std::string last_id = {}) : client(std::make_unique<Client>(e)) {
    thread = std::thread([this, last_id] {
      try {
        client->follow(last_id, [&](const SseEvent& ev) {
          std::lock_guard lock(m);
          events.push_back(ev);
          cv.notify_all();
          return !quit.load();
        });
      } catch (const std::exception& ex) {
        std::lock_guard lock(m);
        failure = ex.what();
      }
      std::lock_guard lock(m);
      quit = true;
      cv.notify_all();
    });
  }
  ~Follower() { stop(); }
  // Waits (bounded) until `done(events)` holds.
  template <class P>
  bool wait(P done) {
    std::unique_lock lock(m);
    return cv.wait_for(lock, kDeadline, [&] { return done(events); });
  }
  // Ends the stream now.
  void stop() {
    quit = true;
    client->cancel();
    if (thread.joinable()) thread.join();
  }
  std::vector<SseEvent> copy() {
    std::lock_guard lock(m);
    return events;
  }
};

inline nlohmann::json data(const SseEvent& e) {
  return nlohmann::json::parse(e.data);
}

// Whether the events hold a "scan" event of `id` in `state`.
inline bool has_state(const std::vector<SseEvent>& evs, const std::string& id, const std::string& state) {
  for (const auto& e : evs)
    if (e.type == "scan") {
      const auto d = data(e);
      if (d["id"] == id && d["state"] == state) return true;
    }
  return false;
}

}  // namespace gonio::api::test
