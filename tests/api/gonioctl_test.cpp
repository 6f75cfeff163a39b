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

struct Outcome {
  int code = -1;
  std::string out;
};

// Runs gonioctl with `args`; its stdout and exit code.
Outcome gonioctl(const std::string& args) {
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

// goniod --sim on a fresh state directory, its API on any free port; stopped with SIGTERM.
struct Goniod {
  TempDir dir;
  pid_t pid = -1;
  int port = 0;
  std::string first_line;

  Goniod() {
    int out[2];
    if (::pipe(out) != 0) return;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, out[1], STDOUT_FILENO);
    posix_spawn_file_actions_addclose(&fa, out[0]);
    const std::string state = (dir.path / "state").string();
    std::vector<std::string> args = {GONIOD_BINARY, "--sim",        "--state-dir", state,         "--api-port",
                                     "0",           "--time-scale", "40",          "--log-level", "warn"};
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
  std::string socket() const { return (dir.path / "state" / "goniod.sock").string(); }
  std::string token_file() const { return (dir.path / "state" / "api-token").string(); }
};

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
