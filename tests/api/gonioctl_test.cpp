// gonioctl against `goniod --sim` as processes: a scan created, validated, started and followed
// to its end, a frame fetched, and the exit codes scripts rely on.

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>

#include "api_harness.h"

extern char** environ;

namespace gonio::api::test {
namespace {

// goniod --sim on a fresh state directory (or `state`), its API on any free port, simulated
// time `time_scale` times as fast as the wall clock; stopped with SIGTERM.
struct Goniod {
  TempDir dir;
  fs::path state;
  pid_t pid = -1;
  int port = 0;
  std::string first_line;

  explicit Goniod(fs::path state_dir = {}, const std::string& time_scale = "40")
      : state(state_dir.empty() ? dir.path / "state" : state_dir) {
    int out[2];
    if (::pipe(out) != 0) return;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, out[1], STDOUT_FILENO);
    posix_spawn_file_actions_addclose(&fa, out[0]);
    std::vector<std::string> args = {GONIOD_BINARY, "--sim",        "--state-dir", state.string(), "--api-port",
                                     "0",           "--time-scale", time_scale,    "--log-level",  "warn"};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    if (posix_spawn(&pid, GONIOD_BINARY, &fa, nullptr, argv.data(), environ) != 0) pid = -1;
    posix_spawn_file_actions_destroy(&fa);
    ::close(out[1]);
    // Its first line says where the API listens (goniod prints it once it is bound).
    char c;
    while (::read(out[0], &c, 1) == 1 && c != '\n') first_line += c;
    ::close(out[0]);  // goniod's later lines go nowhere: it prints none without --run
    if (auto at = first_line.find("127.0.0.1:"); at != std::string::npos)
      port = std::atoi(first_line.c_str() + at + 10);
  }
  ~Goniod() {
    if (pid > 0) {
      ::kill(pid, SIGTERM);
      int status = 0;
      ::waitpid(pid, &status, 0);
    }
  }
  // Killed at once: nothing it holds is written on its way out.
  void kill_now() {
    ::kill(pid, SIGKILL);
    int status = 0;
    ::waitpid(pid, &status, 0);
    pid = -1;
  }
  std::string socket() const { return (state / "goniod.sock").string(); }
  std::string token_file() const { return (state / "api-token").string(); }
};

TEST(GoniodAudit, ACallCutShortBySigkillStaysOnRecordAsInterrupted) {
  TempDir keep;
  const fs::path state = keep.path / "state";
  nlohmann::json entry;
  {
    Goniod g(state, "0.1");  // homing takes some 20 s of the wall clock
    ASSERT_GT(g.port, 0) << "goniod printed: " << g.first_line;
    Endpoint e;
    e.socket = g.socket();
    ASSERT_TRUE(poll_until([&] { return Client(e).get("/v1/status").json()["rig"].value("available", false); },
                           std::chrono::milliseconds(20)))
        << "the simulated rig never answered";
    std::thread homing([e] {
      try {
        Client(e).post("/v1/rig/home");
      } catch (const TransportError&) {  // goniod is killed under it: expected
      }
    });
    struct Join {  // whatever fails below: goniod killed, the thread joined
      Goniod& g;
      std::thread& t;
      ~Join() {
        if (g.pid > 0) g.kill_now();
        if (t.joinable()) t.join();
      }
    } join{g, homing};
    Client c(e);
    // The entry is written before the rig moves: it is there, without an outcome, while it homes.
    ASSERT_TRUE(poll_until(
        [&] {
          const auto j = c.get("/v1/audit").json();
          if (!j.is_object() || j["entries"].empty()) return false;
          entry = j["entries"][0];
          return true;
        },
        std::chrono::milliseconds(10)));
    EXPECT_EQ(entry["route"], "/v1/rig/home");
    EXPECT_TRUE(entry["status"].is_null()) << entry.dump();
    EXPECT_TRUE(entry["outcome"].is_null()) << entry.dump();
    g.kill_now();
  }
  Goniod again(state);
  ASSERT_GT(again.port, 0) << "goniod printed: " << again.first_line;
  const Outcome r = gonioctl("--socket " + again.socket() + " --json audit");
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json after = nlohmann::json::parse(r.out);
  ASSERT_EQ(after["entries"].size(), 1u) << r.out;
  const nlohmann::json& e = after["entries"][0];
  EXPECT_EQ(e["id"], entry["id"]);
  EXPECT_EQ(e["route"], "/v1/rig/home");
  EXPECT_EQ(e["who"], "socket (uid " + std::to_string(::getuid()) + ")");
  EXPECT_TRUE(e["status"].is_null()) << e.dump();
  EXPECT_EQ(e["outcome"], "interrupted: goniod stopped before the call ended");
  const Outcome people = gonioctl("--socket " + again.socket() + " audit");
  EXPECT_TRUE(Contains(people.out, "POST /v1/rig/home {}  -> interrupted: goniod stopped before the call ended"))
      << people.out;
}

TEST(Gonioctl, DrivesAScanOfGoniodSimAndExitsWithCodesScriptsCanTrust) {
  REQUIRE_GL();
  Goniod g;
  ASSERT_GT(g.port, 0) << "goniod printed: " << g.first_line;
  const std::string tcp = "--port " + std::to_string(g.port) + " --token-file " + g.token_file();
  const std::string sock = "--socket " + g.socket();

  Outcome r = gonioctl(sock + " status");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(Contains(r.out, "goniod v1")) << r.out;

  const fs::path spec = g.dir.path / "scan.toml";
  std::ofstream(spec) << planned_spec(4);
  r = gonioctl(sock + " --json scan create " + spec.string());
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string id = nlohmann::json::parse(r.out)["id"];
  r = gonioctl(tcp + " scan validate " + id);
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(Contains(r.out, "valid, predicted")) << r.out;
  r = gonioctl(tcp + " scan start " + id + " --follow");
  EXPECT_EQ(r.code, 0) << r.out;
  for (int k = 1; k <= 4; ++k) EXPECT_TRUE(Contains(r.out, id + "  view " + std::to_string(k) + "/4  ETA ")) << r.out;
  EXPECT_TRUE(Contains(r.out, id + " completed")) << r.out;

  r = gonioctl(sock + " --json scan views " + id);
  EXPECT_EQ(r.code, 0);
  EXPECT_EQ(nlohmann::json::parse(r.out)["views"].size(), 4u);
  const fs::path png = g.dir.path / "f.png";
  r = gonioctl(sock + " scan frame " + id + " 2 -o " + png.string());
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_GT(fs::file_size(png), 1000u);

  // A scan started straight from its file (created first).
  r = gonioctl(sock + " --json scan start " + spec.string());
  EXPECT_EQ(r.code, 0) << r.out;

  // The exit codes.
  EXPECT_EQ(gonioctl("--port " + std::to_string(g.port) + " --token-file /dev/null rig estop").code,
            2);  // no token in it
  r = gonioctl("--port " + std::to_string(g.port) + " scan abort " + id);
  EXPECT_EQ(r.code, 4) << r.out;  // no token: unauthorized (unless the user's own state dir has one)
  EXPECT_EQ(gonioctl(sock + " scan show scan-9999").code, 5);
  r = gonioctl(sock + " scan start " + id);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_TRUE(Contains(r.out, "conflict: scan " + id + " is completed: only a validated scan starts")) << r.out;
  EXPECT_EQ(gonioctl("--socket " + (g.dir.path / "none.sock").string() + " status").code, 3);
  EXPECT_EQ(gonioctl(sock + " scan nonsense").code, 2);
  EXPECT_EQ(gonioctl(sock + " rig move --camera 1,0 --light 0,1,1").code, 1);  // refused by goniod: 2 numbers
}

}  // namespace
}  // namespace gonio::api::test
