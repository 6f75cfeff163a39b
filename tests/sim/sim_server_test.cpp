// gonio-sim's Modbus server as a peer: many clients at once, clients that send slowly or stop
// half way, and every function code that writes registers going through the simulated drives.
// Clients are raw sockets and libmodbus; the server runs in process on an ephemeral port.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <modbus/modbus.h>

#include "../rig_files.h"
#include "gonio/sim/sim_server.h"

namespace gonio::sim {
namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

using gonio::test::sim_rig;

struct Server {
  std::unique_ptr<SimServer> server;
  explicit Server(SimOptions o = {}) {
    server = std::make_unique<SimServer>(sim_rig(), o);
    server->start();
  }
  SimServer* operator->() { return server.get(); }
};

// A blocking TCP connection to the server; -1 if it could not be made.
int connect_raw(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  if (fd >= 0 && ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) return fd;
  if (fd >= 0) ::close(fd);
  return -1;
}

bool send_all(int fd, const std::string& bytes) {
  return ::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(bytes.size());
}

// Waits (at the socket, up to `seconds`) for bytes or the end of the stream. What arrived ("" at
// the end of the stream or on a reset); nullopt-like "timeout" flag through `timed_out`.
std::string await(int fd, double seconds, bool* timed_out = nullptr) {
  pollfd p{fd, POLLIN, 0};
  const bool ready = ::poll(&p, 1, static_cast<int>(seconds * 1000)) == 1;
  if (timed_out) *timed_out = !ready;
  if (!ready) return {};
  char buf[512];
  const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
  return n > 0 ? std::string(buf, static_cast<std::size_t>(n)) : std::string();
}

// A Modbus TCP request: MBAP header for `unit`, then the PDU.
std::string adu(int unit, const std::string& pdu, std::uint16_t transaction = 1) {
  std::string s;
  s += static_cast<char>(transaction >> 8);
  s += static_cast<char>(transaction & 0xff);
  s += std::string(2, '\0');
  s += static_cast<char>((pdu.size() + 1) >> 8);
  s += static_cast<char>((pdu.size() + 1) & 0xff);
  s += static_cast<char>(unit);
  return s + pdu;
}
std::string be(std::initializer_list<int> words) {
  std::string s;
  for (int w : words) {
    s += static_cast<char>((w >> 8) & 0xff);
    s += static_cast<char>(w & 0xff);
  }
  return s;
}
std::string read_request(int unit, int address, int count, std::uint16_t transaction = 1) {
  return adu(unit, std::string("\x03") + be({address, count}), transaction);
}

// libmodbus as a client, as the drivers use it: 200 ms per request.
struct Client {
  modbus_t* ctx = nullptr;
  explicit Client(int port, int unit = 1) {
    ctx = modbus_new_tcp("127.0.0.1", port);
    modbus_set_response_timeout(ctx, 0, 200000);
    modbus_set_slave(ctx, unit);
    if (modbus_connect(ctx) != 0) {
      modbus_free(ctx);
      ctx = nullptr;
    }
  }
  ~Client() {
    if (ctx) {
      modbus_close(ctx);
      modbus_free(ctx);
    }
  }
  // One read of 10 registers; its round trip in seconds, or -1 where it failed.
  double timed_read() {
    std::uint16_t regs[10];
    const auto t0 = Clock::now();
    return modbus_read_registers(ctx, 0, 10, regs) == 10 ? since(t0) : -1.0;
  }
};

// Room for `n` descriptors in this process, where the hard limit allows.
bool allow_descriptors(rlim_t n) {
  rlimit r{};
  if (getrlimit(RLIMIT_NOFILE, &r) != 0) return false;
  if (r.rlim_cur >= n) return true;
  if (r.rlim_max != RLIM_INFINITY && r.rlim_max < n) return false;
  r.rlim_cur = n;
  return setrlimit(RLIMIT_NOFILE, &r) == 0;
}

// 1,100 clients at once (the server's side of them well past FD_SETSIZE, 1,024): the server
// keeps answering a client that was there first, and answers the last one to arrive.
TEST(SimServer, ServesAWellBehavedClientThroughAFloodOfConnections) {
  constexpr int kFlood = 1100;
  if (!allow_descriptors(2 * kFlood + 200))
    GTEST_SKIP() << "this process may not open " << 2 * kFlood + 200 << " descriptors";
  SimOptions o;
  o.max_connections = kFlood + 1;
  Server s(o);
  Client good(s->port());
  ASSERT_NE(good.ctx, nullptr);
  std::vector<int> flood;
  double slowest = 0;
  int reads = 0;
  for (int i = 0; i < kFlood; ++i) {
    const int fd = connect_raw(s->port());
    ASSERT_GE(fd, 0) << "connection " << i << ": " << std::strerror(errno);
    flood.push_back(fd);
    if (i % 20 == 0) {
      const double t = good.timed_read();
      ASSERT_GE(t, 0.0) << "the well-behaved client's read failed after " << i
                        << " connections: " << modbus_strerror(errno);
      slowest = std::max(slowest, t);
      ++reads;
    }
  }
  // The last to arrive is answered: every connection before it was accepted, in order.
  ASSERT_TRUE(send_all(flood.back(), read_request(1, 0, 2, 77)));
  const std::string answer = await(flood.back(), 2.0);
  ASSERT_EQ(answer.size(), 9u + 4u);
  EXPECT_EQ(answer.substr(0, 2), be({77}));
  EXPECT_EQ(s->connection_counts().open, kFlood + 1);
  EXPECT_EQ(s->connection_counts().refused, 0);
  for (int i = 0; i < 20; ++i, ++reads) slowest = std::max(slowest, good.timed_read());
  EXPECT_GE(slowest, 0.0);
  EXPECT_LT(slowest, 0.1) << "over " << reads << " reads";
  for (int fd : flood) ::close(fd);
  RecordProperty("slowest_read_ms", static_cast<int>(slowest * 1000));
}

// Beyond max_connections a client is closed on arrival (it reads the end of the stream): of
// 1,100 that come, those within the maximum are served, and so is the one that was there first.
TEST(SimServer, ClosesConnectionsBeyondItsMaximum) {
  constexpr int kMore = 1100;
  if (!allow_descriptors(kMore + 200)) GTEST_SKIP() << "this process may not open " << kMore + 200 << " descriptors";
  SimOptions o;
  o.max_connections = 8;
  Server s(o);
  Client good(s->port());
  ASSERT_NE(good.ctx, nullptr);
  std::vector<int> more;
  for (int i = 0; i < kMore; ++i) {
    more.push_back(connect_raw(s->port()));
    ASSERT_GE(more.back(), 0) << "connection " << i << ": " << std::strerror(errno);
  }
  int answered = 0, closed = 0;
  for (int fd : more) {
    send_all(fd, read_request(2, 9, 1));  // a refused one may already be closed: then this fails
    bool timed_out = false;
    const std::string a = await(fd, 2.0, &timed_out);
    ASSERT_FALSE(timed_out) << "neither answered nor closed in 2 s";
    (a.empty() ? closed : answered) += 1;
    ::close(fd);
  }
  EXPECT_EQ(answered, 7);
  EXPECT_EQ(closed, kMore - 7);
  EXPECT_EQ(s->connection_counts().refused, kMore - 7);
  EXPECT_GE(good.timed_read(), 0.0);
}

// One client sends a request a byte every 0.4 s, another half a request and then nothing: a
// well-behaved client's reads meanwhile take a few milliseconds (its timeout is 200 ms), and
// both are closed once their request has been incomplete for request_timeout.
TEST(SimServer, ASlowOrHalfSentRequestDelaysNoOtherClient) {
  SimOptions o;
  o.request_timeout = 0.5;
  Server s(o);
  Client good(s->port());
  ASSERT_NE(good.ctx, nullptr);
  const int half = connect_raw(s->port()), drip = connect_raw(s->port());
  ASSERT_GE(half, 0);
  ASSERT_GE(drip, 0);
  const std::string request = read_request(1, 0, 10);
  const auto t0 = Clock::now();
  ASSERT_TRUE(send_all(half, request.substr(0, 5)));
  std::size_t dripped = 0;
  auto next_drip = t0;
  double half_closed = -1, drip_closed = -1, slowest = 0;
  int reads = 0;
  // The drip is paced by the clock between the good client's reads; each bad connection is
  // known closed when it reads the end of its stream.
  while ((half_closed < 0 || drip_closed < 0) && since(t0) < 5.0) {
    if (drip_closed < 0 && Clock::now() >= next_drip && dripped < request.size()) {
      send_all(drip, request.substr(dripped++, 1));
      next_drip += std::chrono::milliseconds(400);
    }
    const double t = good.timed_read();
    ASSERT_GE(t, 0.0) << "the well-behaved client's read failed: " << modbus_strerror(errno);
    slowest = std::max(slowest, t);
    ++reads;
    bool timed_out = false;
    if (half_closed < 0 && (await(half, 0, &timed_out), !timed_out)) half_closed = since(t0);
    if (drip_closed < 0 && (await(drip, 0, &timed_out), !timed_out)) drip_closed = since(t0);
  }
  EXPECT_LT(slowest, 0.05) << "over " << reads << " reads";
  EXPECT_GT(reads, 100);
  EXPECT_GE(half_closed, 0.5);
  EXPECT_LT(half_closed, 0.8);
  EXPECT_GE(drip_closed, 0.5);
  EXPECT_LT(drip_closed, 0.8);
  EXPECT_LE(dripped, 3u);  // closed before its request was whole
  EXPECT_EQ(s->connection_counts().timed_out, 2);
  ::close(half);
  ::close(drip);
  RecordProperty("slowest_read_us", static_cast<int>(slowest * 1e6));
}

TEST(SimServer, ClosesAConnectionSilentForItsIdleTimeout) {
  SimOptions o;
  o.idle_timeout = 0.3;
  Server s(o);
  const int fd = connect_raw(s->port());
  ASSERT_GE(fd, 0);
  ASSERT_TRUE(send_all(fd, read_request(1, 0, 1)));
  ASSERT_EQ(await(fd, 1.0).size(), 11u);
  const auto t0 = Clock::now();
  bool timed_out = false;
  EXPECT_EQ(await(fd, 2.0, &timed_out), "");
  EXPECT_FALSE(timed_out);
  EXPECT_GE(since(t0), 0.28);
  EXPECT_LT(since(t0), 0.6);
  EXPECT_EQ(s->connection_counts().timed_out, 1);
  ::close(fd);
}

// An injected reply delay makes each answer late, in order, without holding up the server: two
// requests sent together are both answered one delay later, not two.
TEST(SimServer, AReplyDelayMakesAnswersLateInOrder) {
  Server s;
  s->set_reply_delay(0.15);
  const int fd = connect_raw(s->port());
  ASSERT_GE(fd, 0);
  const auto t0 = Clock::now();
  ASSERT_TRUE(send_all(fd, read_request(1, 9, 1, 1) + read_request(2, 9, 1, 2)));
  std::string answers;
  while (answers.size() < 22 && since(t0) < 1.0) answers += await(fd, 1.0);
  const double late = since(t0);
  ASSERT_EQ(answers.size(), 22u);
  EXPECT_EQ(answers.substr(0, 2), be({1}));
  EXPECT_EQ(answers.substr(11, 2), be({2}));
  EXPECT_GE(late, 0.15);
  EXPECT_LT(late, 0.28);
  ::close(fd);
}

// At a time scale the machine cannot integrate in 1 ms steps (here a million simulated seconds
// per second) each request is still answered at once; it once integrated without end, ever
// further behind (found by sim_modbus_fuzz).
TEST(SimServer, AnswersPromptlyAtATimeScaleItCannotIntegrate) {
  SimOptions o;
  o.time_scale = 1e6;
  Server s(o);
  double slowest = 0;
  for (int i = 0; i < 50; ++i) {
    const auto t0 = Clock::now();
    EXPECT_EQ(s->exchange(read_request(1, 9, 1)).answers.size(), 11u);
    slowest = std::max(slowest, since(t0));
  }
  EXPECT_LT(slowest, 0.05);
}

// Registers of gonio's profile (docs/drivers.md) and the sim's camera arm (unit 2).
constexpr int kTarget = 0, kVelocity = 4, kAcceleration = 6, kControl = 8, kStatus = 9;
constexpr std::uint16_t kEnable = 1, kStart = 2, kHome = 4, kQuickStop = 16;
constexpr std::uint16_t kMoving = 4, kQuickStopped = 128, kHomed = 2;

// Enables and homes a unit (home is where it stands), then starts a move to `counts`.
void start_move(modbus_t* ctx, int counts) {
  const std::uint16_t enable = kEnable, home = kEnable | kHome, start = kEnable | kStart;
  ASSERT_EQ(modbus_write_registers(ctx, kControl, 1, &enable), 1);
  ASSERT_EQ(modbus_write_registers(ctx, kControl, 1, &home), 1);
  std::uint16_t status = 0;
  const auto t0 = Clock::now();
  while (!(status & kHomed) && since(t0) < 2.0) ASSERT_EQ(modbus_read_registers(ctx, kStatus, 1, &status), 1);
  ASSERT_TRUE(status & kHomed);
  const std::uint16_t motion[] = {0, 30000, 0, 60000};  // 30 deg/s, 60 deg/s^2
  ASSERT_EQ(modbus_write_registers(ctx, kVelocity, 4, motion), 4);
  const std::uint16_t target[] = {static_cast<std::uint16_t>(counts >> 16),
                                  static_cast<std::uint16_t>(counts & 0xffff)};
  ASSERT_EQ(modbus_write_registers(ctx, kTarget, 2, target), 2);
  ASSERT_EQ(modbus_write_registers(ctx, kControl, 1, &enable), 1);
  ASSERT_EQ(modbus_write_registers(ctx, kControl, 1, &start), 1);
  ASSERT_EQ(modbus_read_registers(ctx, kStatus, 1, &status), 1);
  ASSERT_TRUE(status & kMoving);
}

std::vector<std::string> lines(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> out;
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

// Mask write (0x16) and read/write multiple (0x17) are register writes like any other: a target
// they carry is in the target log, a quick stop they carry stops the drive.
TEST(SimServer, MaskWriteAndReadWriteMultipleActOnTheDrive) {
  const std::string log = ::testing::TempDir() + "gonio-sim-fc-targets.log";
  std::remove(log.c_str());
  SimOptions o;
  o.time_scale = 1.0;  // a 60 deg move takes 2.5 s: long enough to stop it
  o.target_log = log;
  Server s(o);
  Client cam(s->port(), 2);
  ASSERT_NE(cam.ctx, nullptr);

  // 0x17: the target's two words written, the status read back in the same request.
  const std::uint16_t target[] = {0, 1000};
  std::uint16_t status = 0;
  ASSERT_EQ(modbus_write_and_read_registers(cam.ctx, kTarget, 2, target, kStatus, 1, &status), 1);
  // 0x16: the target's low word becomes 2000 (AND 0 keeps nothing, OR sets it).
  ASSERT_EQ(modbus_mask_write_register(cam.ctx, kTarget + 1, 0x0000, 2000), 1);
  std::vector<ReceivedTarget> got = s->received_targets();
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0].unit, 2);
  EXPECT_EQ(got[0].counts, 1000);
  EXPECT_EQ(got[1].counts, 2000);
  EXPECT_EQ(lines(log), (std::vector<std::string>{"camera_arm 2 1000", "camera_arm 2 2000"}));

  // A quick stop by mask write: the control word keeps its other bits (AND), gains the quick
  // stop (OR where the AND mask is 0).
  ASSERT_NO_FATAL_FAILURE(start_move(cam.ctx, 60000));
  ASSERT_EQ(modbus_mask_write_register(cam.ctx, kControl, static_cast<std::uint16_t>(~kQuickStop), kQuickStop), 1);
  std::uint16_t control = 0;
  ASSERT_EQ(modbus_read_registers(cam.ctx, kControl, 1, &control), 1);
  EXPECT_EQ(control, kEnable | kStart | kQuickStop);
  ASSERT_EQ(modbus_read_registers(cam.ctx, kStatus, 1, &status), 1);
  EXPECT_TRUE(status & kQuickStopped) << status;
  EXPECT_FALSE(status & kMoving) << status;
  EXPECT_LT(s->joints().camera_elevation, 0.5 * 60 * 3.14159265 / 180);
  EXPECT_EQ(s->received_targets().size(), 3u);

  // A quick stop by read/write multiple, on the turntable: its status in the same answer says so.
  Client table(s->port(), 1);
  ASSERT_NE(table.ctx, nullptr);
  ASSERT_NO_FATAL_FAILURE(start_move(table.ctx, 90000));
  const std::uint16_t stop = kEnable | kQuickStop;
  ASSERT_EQ(modbus_write_and_read_registers(table.ctx, kControl, 1, &stop, kStatus, 1, &status), 1);
  EXPECT_TRUE(status & kQuickStopped) << status;
  EXPECT_FALSE(status & kMoving) << status;
  EXPECT_LT(s->joints().turntable, 0.5 * 90 * 3.14159265 / 180);
  EXPECT_EQ(lines(log).size(), 4u);
  std::remove(log.c_str());
}

// A write the server refuses (an exception answer) changes no register and enters no target.
TEST(SimServer, ARefusedWriteIsNeitherDoneNorLogged) {
  Server s;
  Client cam(s->port(), 2);
  ASSERT_NE(cam.ctx, nullptr);
  std::uint16_t values[100] = {0, 4321};
  // Past the end of the unit's registers: illegal data address.
  EXPECT_EQ(modbus_write_registers(cam.ctx, kTarget, 100, values), -1);
  EXPECT_EQ(errno, EMBXILADD);
  std::uint16_t status = 0;
  EXPECT_EQ(modbus_write_and_read_registers(cam.ctx, kTarget, 2, values, 200, 1, &status), -1);
  EXPECT_EQ(errno, EMBXILADD);
  // A byte count that does not match the register count: illegal data value.
  const int fd = connect_raw(s->port());
  ASSERT_TRUE(send_all(fd, adu(2, std::string("\x10") + be({kTarget, 2}) + std::string(1, '\x03') + be({0, 4321}))));
  EXPECT_EQ(await(fd, 1.0), adu(2, "\x90\x03"));
  ::close(fd);
  EXPECT_TRUE(s->received_targets().empty());
  std::uint16_t target[2] = {9, 9};
  ASSERT_EQ(modbus_read_registers(cam.ctx, kTarget, 2, target), 2);
  EXPECT_EQ(target[0], 0);
  EXPECT_EQ(target[1], 0);
}

// The framing, without a socket: requests answered in order however the stream is cut;
// exceptions for what the server does not do; a stream that is not Modbus TCP closes.
TEST(SimServer, FramesAndAnswersAByteStream) {
  Server s;
  // Two requests in one go and a third begun: two answers, 5 bytes kept waiting.
  const std::string two = read_request(1, 9, 1, 1) + read_request(2, 9, 1, 2);
  SimServer::Exchange e = s->exchange(two + read_request(3, 9, 1, 3).substr(0, 5));
  EXPECT_FALSE(e.closed);
  EXPECT_EQ(e.incomplete, 5u);
  ASSERT_EQ(e.answers.size(), 2 * 11u);
  EXPECT_EQ(e.answers.substr(0, 2), be({1}));
  EXPECT_EQ(e.answers.substr(11, 2), be({2}));
  // Function codes it does not serve, a unit it does not have, a short read.
  EXPECT_EQ(s->exchange(adu(1, std::string("\x01") + be({0, 1}))).answers, adu(1, "\x81\x01"));
  EXPECT_EQ(s->exchange(adu(9, std::string("\x03") + be({0, 1}))).answers, adu(9, "\x83\x0b"));
  EXPECT_EQ(s->exchange(adu(1, std::string("\x03") + be({0}))).answers, adu(1, "\x83\x03"));
  EXPECT_EQ(s->exchange(read_request(1, 0, 126)).answers, adu(1, "\x83\x03"));
  // Not Modbus TCP: closed, and why.
  std::string bad = read_request(1, 0, 1);
  bad[3] = 1;
  e = s->exchange(bad);
  EXPECT_TRUE(e.closed);
  EXPECT_EQ(e.why, "protocol id 1 is not Modbus's (0)");
  bad = read_request(1, 0, 1);
  bad[4] = 1;  // length 262
  e = s->exchange(bad);
  EXPECT_TRUE(e.closed);
  EXPECT_EQ(e.why, "a request of length 262 (Modbus TCP: 2 to 254)");
}

}  // namespace
}  // namespace gonio::sim
