// Modbus RTU through gonio's link, over a real serial line pair: two pseudo-terminals joined by
// socat, a libmodbus RTU device on the far end.

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <modbus/modbus.h>

#include "gonio/motion/modbus_link.h"

namespace gonio::drivers {
namespace {

// socat with two linked pseudo-terminals; their paths are read from its log (its readiness).
struct SerialPair {
  pid_t pid = -1;
  std::vector<std::string> ends;
  SerialPair() {
    int err[2];
    if (pipe(err) != 0) return;
    pid = fork();
    if (pid == 0) {
      dup2(err[1], STDERR_FILENO);
      close(err[0]);
      close(err[1]);
      execlp("socat", "socat", "-d", "-d", "pty,raw,echo=0", "pty,raw,echo=0", static_cast<char*>(nullptr));
      _exit(127);
    }
    close(err[1]);
    std::string line;
    char c;
    const std::regex pty("PTY is (/dev/pts/[0-9]+)");
    while (ends.size() < 2 && read(err[0], &c, 1) == 1) {
      if (c != '\n') {
        line += c;
        continue;
      }
      std::smatch m;
      if (std::regex_search(line, m, pty)) ends.push_back(m[1]);
      if (line.find("starting data transfer loop") != std::string::npos) break;
      line.clear();
    }
    close(err[0]);
  }
  ~SerialPair() {
    if (pid > 0) {
      kill(pid, SIGTERM);
      waitpid(pid, nullptr, 0);
    }
  }
};

TEST(ModbusRtu, ReadsAndWritesOverASerialLine) {
  SerialPair line;
  if (line.pid <= 0 || line.ends.size() < 2) GTEST_SKIP() << "socat could not make a pseudo-terminal pair";

  // The device: unit 7, 16 holding registers.
  std::atomic<bool> stop{false};
  modbus_t* device = modbus_new_rtu(line.ends[1].c_str(), 115200, 'N', 8, 1);
  ASSERT_NE(device, nullptr);
  modbus_set_slave(device, 7);
  ASSERT_EQ(modbus_connect(device), 0) << modbus_strerror(errno);
  modbus_set_indication_timeout(device, 0, 50000);  // wakes to notice `stop`
  modbus_mapping_t* map = modbus_mapping_new(0, 0, 16, 0);
  std::thread server([&] {
    std::uint8_t query[MODBUS_RTU_MAX_ADU_LENGTH];
    while (!stop) {
      const int rc = modbus_receive(device, query);
      if (rc > 0) modbus_reply(device, query, rc, map);
    }
  });

  Connection c;
  c.device = line.ends[0];
  c.baud = 115200;
  c.timeout = 0.3;
  c.reconnect_attempts = 0;
  ModbusLink link(c);
  link.connect();
  const std::uint16_t out[2] = {0x1234, 0xBEEF};
  link.write(7, 3, 2, out);
  std::uint16_t in[2] = {};
  link.read(7, 3, 2, in);
  EXPECT_EQ(in[0], 0x1234);
  EXPECT_EQ(in[1], 0xBEEF);
  EXPECT_EQ(map->tab_registers[4], 0xBEEF);
  // Nobody answers for unit 9 on this line: a timeout, reported as such.
  try {
    link.read(9, 0, 1, in);
    ADD_FAILURE() << "unit 9 answered";
  } catch (const LinkError& e) {
    EXPECT_NE(std::string(e.what()).find("unit 9"), std::string::npos) << e.what();
  }

  stop = true;
  server.join();
  modbus_mapping_free(map);
  modbus_close(device);
  modbus_free(device);
}

}  // namespace
}  // namespace gonio::drivers
