// goniod as a Type=notify service: run with NOTIFY_SOCKET on a datagram socket this test owns
// and WATCHDOG_USEC set, it sends READY=1, then WATCHDOG=1 pings, and STOPPING=1 on SIGTERM.

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>

#include "api_harness.h"

extern char** environ;

namespace gonio::api::test {
namespace {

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
  std::vector<std::string> args = {GONIOD_BINARY, "--sim", "--state-dir", state, "--api-port", "0", "--log-level", "warn"};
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
    return n > 0 ? std::string(buf, static_cast<std::size_t>(n)) : std::string("(nothing: ") + std::strerror(errno) + ")";
  };
  std::vector<std::string> got;
  got.push_back(next());
  EXPECT_EQ(got.back(), "READY=1");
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
