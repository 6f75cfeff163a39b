// goniod as a Type=notify service: run with NOTIFY_SOCKET on a datagram socket this test owns
// and WATCHDOG_USEC set, it sends READY=1, then WATCHDOG=1 pings, and STOPPING=1 on SIGTERM.
// In process: READY=1 waits for the rig's state, and the pings stop while a scan is stuck.

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>
#include <mutex>

#include "api_harness.h"
#include "gonio/api/service.h"

extern char** environ;

namespace gonio::api::test {
namespace {

// A datagram socket the test owns, as systemd's NOTIFY_SOCKET; each read bounded.
struct NotifySocket {
  TempDir d;
  std::string path = (d.path / "notify").string();
  int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  NotifySocket() {
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::strncpy(addr.sun_path, path.c_str(), sizeof addr.sun_path - 1);
    EXPECT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0) << std::strerror(errno);
    timeval t{60, 0};
    ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &t, sizeof t);
  }
  ~NotifySocket() { ::close(fd); }
  NotifySocket(const NotifySocket&) = delete;
  NotifySocket& operator=(const NotifySocket&) = delete;
  std::string next() {
    char buf[512];
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    return n > 0 ? std::string(buf, static_cast<std::size_t>(n))
                 : std::string("(nothing: ") + std::strerror(errno) + ")";
  }
};

// This process as a service of systemd's: NOTIFY_SOCKET and WATCHDOG_USEC set while it lives.
struct AsService {
  AsService(const std::string& socket, const char* watchdog_usec) {
    ::setenv("NOTIFY_SOCKET", socket.c_str(), 1);
    ::unsetenv("WATCHDOG_PID");
    if (watchdog_usec) ::setenv("WATCHDOG_USEC", watchdog_usec, 1);
  }
  ~AsService() {
    ::unsetenv("NOTIFY_SOCKET");
    ::unsetenv("WATCHDOG_USEC");
  }
};

// READY=1 only once the rig's state is known: STATUS= says why not while it is not. The
// engine's check against a rig that does not answer (nothing listens on its port) and one that
// does (the simulator).
TEST(GoniodService, ReadyOnlyOnceTheRigsStateIsKnown) {
  Harness h;
  EXPECT_EQ(h.engine->why_rig_unknown(), "");
  auto silent = h.sim.rig();
  silent.connection.port = 1;  // privileged and unserved on loopback: refused at once
  TempDir d;
  gdm::EngineOptions o;
  o.state_dir = d.path / "state";
  gdm::ScanEngine unanswered(std::make_unique<rig::Rig>(silent, h.sim.devices()), std::move(o));
  const std::string why = unanswered.why_rig_unknown();
  EXPECT_TRUE(Contains(why, "the rig does not answer")) << why;

  NotifySocket sock;
  AsService service_env(sock.path, nullptr);
  int asked = 0;
  gonio::api::ServiceNotifier service([] { return std::string(); });
  service.ready_when(
      [&]() -> std::string {
        // Twice the silent rig, then the simulator's.
        return ++asked <= 2 ? unanswered.why_rig_unknown() : h.engine->why_rig_unknown();
      },
      std::chrono::milliseconds(10));
  for (int k = 0; k < 2; ++k) {
    const std::string m = sock.next();
    EXPECT_TRUE(Contains(m, "STATUS=waiting: the rig does not answer")) << m;
    EXPECT_FALSE(Contains(m, "READY=1")) << m;
  }
  EXPECT_EQ(sock.next(), "READY=1\nSTATUS=ready");
  EXPECT_TRUE(service.is_ready());
  EXPECT_EQ(asked, 3);
}

// The watchdog pings while a scan makes progress and stop while it is stuck (its processing
// thread held after view 2 by the test's gate: nothing is planned, moved, captured or committed);
// released, the pings come back.
TEST(GoniodService, WatchdogPingsStopWhileAScanIsStuck) {
  REQUIRE_GL();
  Harness h;
  NotifySocket sock;
  AsService service_env(sock.path, "100000");  // a check every 50 ms
  constexpr std::chrono::duration<double> kStall(1.0);
  gonio::api::ServiceNotifier service([&] { return h.engine->why_unhealthy(kStall); });
  EXPECT_EQ(service.watchdog(), std::chrono::microseconds(100000));
  service.ready_when([] { return std::string(); }, std::chrono::milliseconds(10));
  EXPECT_EQ(sock.next(), "READY=1\nSTATUS=ready");
  EXPECT_EQ(sock.next(), "WATCHDOG=1");  // idle: healthy

  Client c(h.tcp());
  h.gate.arm(1);
  const Reply r = c.post("/v1/scans", planned_spec(6), "application/toml");
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string id = r.json()["id"];
  ASSERT_EQ(c.post("/v1/scans/" + id + "/start").status, 200);
  ASSERT_TRUE(h.gate.wait_held());
  // Held: within a bounded number of checks the pings give way to the reason, and none comes
  // while it is held.
  std::string m;
  int pings = 0;
  for (int k = 0; k < 400 && !Contains(m, "STATUS=unhealthy"); ++k) {
    m = sock.next();
    if (m == "WATCHDOG=1") ++pings;
  }
  ASSERT_TRUE(Contains(m, "STATUS=unhealthy: scan " + id + " has made no progress for")) << m;
  EXPECT_TRUE(Contains(m, "stuck")) << m;
  for (int k = 0; k < 5; ++k) {
    m = sock.next();
    EXPECT_TRUE(Contains(m, "STATUS=unhealthy")) << "a ping while the scan is stuck: " << m;
  }
  h.gate.release();
  do {
    m = sock.next();
  } while (Contains(m, "STATUS=unhealthy"));
  EXPECT_EQ(m, "WATCHDOG=1\nSTATUS=ready") << "the pings did not come back once the scan went on";
  std::printf("pings before the stall was seen: %d\n", pings);
  c.post("/v1/scans/" + id + "/abort");
  service.stopping();
}

// A journal that takes no writes (ScanEngine::storage_fault) is said in STATUS= while the pings
// go on: a restart would not free the disk. Once it is gone, STATUS=ready again.
TEST(GoniodService, AStorageFaultIsSaidWhileThePingsGoOn) {
  NotifySocket sock;
  AsService service_env(sock.path, "100000");
  std::mutex m;
  std::string fault = "journal: database or disk is full (the state of scan scan-0001 is held in memory)";
  gonio::api::ServiceNotifier service([] { return std::string(); },
                                      [&] {
                                        std::lock_guard lock(m);
                                        return fault;
                                      });
  service.ready_when([] { return std::string(); }, std::chrono::milliseconds(10));
  EXPECT_EQ(sock.next(), "READY=1\nSTATUS=ready");
  std::string said = sock.next();
  EXPECT_EQ(
      said,
      "WATCHDOG=1\nSTATUS=degraded: journal: database or disk is full (the state of scan scan-0001 is held in memory)");
  {
    std::lock_guard lock(m);
    fault.clear();
  }
  do said = sock.next();
  while (Contains(said, "STATUS=degraded"));
  EXPECT_EQ(said, "WATCHDOG=1\nSTATUS=ready");
  EXPECT_EQ(sock.next(), "WATCHDOG=1");
  service.stopping();
}

TEST(GoniodService, NotifiesReadyWatchdogAndStopping) {
  TempDir d;
  const std::string path = (d.path / "notify").string();
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  ASSERT_GE(fd, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::strncpy(addr.sun_path, path.c_str(), sizeof addr.sun_path - 1);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0) << std::strerror(errno);
  timeval t{60, 0};  // bounds each wait for a message
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &t, sizeof t);

  std::vector<std::string> env;
  for (char** e = environ; *e; ++e)
    if (std::strncmp(*e, "NOTIFY_SOCKET=", 14) != 0 && std::strncmp(*e, "WATCHDOG_", 9) != 0) env.push_back(*e);
  env.push_back("NOTIFY_SOCKET=" + path);
  env.push_back("WATCHDOG_USEC=200000");  // a ping every 0.1 s
  std::vector<char*> envp;
  for (auto& e : env) envp.push_back(e.data());
  envp.push_back(nullptr);
  const std::string state = (d.path / "state").string();
  std::vector<std::string> args = {GONIOD_BINARY, "--sim", "--state-dir", state,
                                   "--api-port",  "0",     "--log-level", "warn"};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = -1;
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  ASSERT_EQ(posix_spawn(&pid, GONIOD_BINARY, &fa, nullptr, argv.data(), envp.data()), 0);
  posix_spawn_file_actions_destroy(&fa);

  auto next = [&] {
    char buf[512];
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    return n > 0 ? std::string(buf, static_cast<std::size_t>(n))
                 : std::string("(nothing: ") + std::strerror(errno) + ")";
  };
  std::vector<std::string> got;
  got.push_back(next());
  // The simulated rig answers at once: ready with nothing to wait for.
  EXPECT_EQ(got.back(), "READY=1\nSTATUS=ready");
  int pings = 0;
  while (pings < 3) {
    got.push_back(next());
    if (got.back() != "WATCHDOG=1") break;
    ++pings;
  }
  EXPECT_EQ(pings, 3) << got.back();
  ::kill(pid, SIGTERM);
  std::string last;
  do {
    last = next();
  } while (last == "WATCHDOG=1");
  EXPECT_EQ(last, "STOPPING=1");
  int status = 0;
  ::waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  ::close(fd);
}

}  // namespace
}  // namespace gonio::api::test
