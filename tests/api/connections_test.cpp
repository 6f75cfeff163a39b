// How goniod's listeners take connections (daemon/api/src/connections.h), from raw sockets: a
// request without a body's length is served as bodiless, the e-stop gets through however many
// slow clients and event streams hold the workers, a request whose client left while it waited
// for a worker never acts, and slow heads, slow bodies and too many connections are cut off.

#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <chrono>

#include "api_harness.h"

namespace gonio::api::test {
namespace {

using Clock = std::chrono::steady_clock;

int connect_tcp(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (fd < 0 || ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0)
    ADD_FAILURE() << "cannot connect to " << port;
  return fd;
}

int connect_unix(const fs::path& path) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::strncpy(a.sun_path, path.c_str(), sizeof a.sun_path - 1);
  if (fd < 0 || ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0)
    ADD_FAILURE() << "cannot connect to " << path;
  return fd;
}

// A connection the test holds open, closed at the end of its scope.
struct Connection {
  int fd;
  explicit Connection(int f) : fd(f) {}
  ~Connection() {
    if (fd >= 0) ::close(fd);
  }
  Connection(Connection&& o) noexcept : fd(o.fd) { o.fd = -1; }
  Connection(const Connection&) = delete;
  void send(const std::string& bytes) const {
    ASSERT_EQ(::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL), static_cast<ssize_t>(bytes.size()));
  }
  // The status of the reply that arrives within `timeout`; 0 if none came, -1 if the connection
  // was closed without one.
  int status(std::chrono::milliseconds timeout) const { return reply(timeout).first; }
  // The status and the reply's first bytes.
  std::pair<int, std::string> reply(std::chrono::milliseconds timeout) const {
    std::string in;
    const auto end = Clock::now() + timeout;
    while (in.find("\r\n\r\n") == std::string::npos) {
      pollfd p{fd, POLLIN, 0};
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now()).count();
      if (left <= 0 || ::poll(&p, 1, static_cast<int>(left)) <= 0) return {0, in};
      char buf[4096];
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n <= 0) return {-1, in};
      in.append(buf, static_cast<std::size_t>(n));
    }
    // The body: Content-Length bytes after the head.
    const std::size_t head = in.find("\r\n\r\n") + 4, at = in.find("Content-Length: ");
    const std::size_t want = head + (at < head ? std::strtoull(in.c_str() + at + 16, nullptr, 10) : 0);
    while (in.size() < want) {
      pollfd p{fd, POLLIN, 0};
      char buf[4096];
      if (::poll(&p, 1, 1000) <= 0) break;
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n <= 0) break;
      in.append(buf, static_cast<std::size_t>(n));
    }
    return {std::atoi(in.c_str() + in.find(' ') + 1), in};
  }
  void close() {
    ::close(fd);
    fd = -1;
  }
};

// What curl sends for `curl -X POST -H "Authorization: Bearer T" http://127.0.0.1:P/PATH`: no
// Content-Length, no Transfer-Encoding.
std::string curl_post(const std::string& path, int port, const std::string& token = kToken) {
  return "POST " + path + " HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) +
         "\r\nUser-Agent: curl/7.88.1\r\nAccept: */*\r\nAuthorization: Bearer " + token + "\r\n\r\n";
}

bool estopped(gdm::ScanEngine& engine) {
  return Contains(engine.rig_status(), "estopped");
}

gdm::ApiConfig patient_config() {
  gdm::ApiConfig c = Harness::small_config();
  // The test's slow clients stay for the whole test: none is cut off before the e-stop is sent.
  c.header_timeout_s = 60;
  c.timeout_s = 60;
  return c;
}

// Every worker busy: `threads - max_event_clients` requests whose bodies never come, and
// `max_event_clients` event streams; and as many clients again whose heads never end.
struct Siege {
  std::vector<Connection> held;
  std::vector<std::unique_ptr<Follower>> streams;

  Siege(Harness& h, const gdm::ApiConfig& c, bool socket) {
    auto open = [&] { return Connection(socket ? connect_unix(h.server->socket()) : connect_tcp(h.server->port())); };
    for (int k = 0; k < c.threads; ++k) {
      held.push_back(open());
      held.back().send("G");
    }
    for (int k = 0; k < c.max_event_clients; ++k) {
      streams.push_back(std::make_unique<Follower>(socket ? h.unix_socket() : h.tcp()));
      EXPECT_TRUE(
          streams.back()->wait([](const auto& evs) { return !evs.empty(); }))  // its snapshot: it holds a worker
          << "stream " << k << ": " << streams.back()->failure;
    }
    for (int k = 0; k < c.threads - c.max_event_clients; ++k) {
      held.push_back(open());
      held.back().send("POST /v1/rig/jog HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + kToken +
                       "\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{\"axis\": ");
    }
    // Every worker taken before the test goes on (a bounded poll: the server's threads take them).
    EXPECT_TRUE(poll_until([&] { return h.server->load(!socket).busy_workers == c.threads; }));
  }
};

TEST(ApiConnections, APostWithoutContentLengthIsServedAsBodiless) {
  Harness h;
  for (const bool socket : {false, true}) {
    Connection c(socket ? connect_unix(h.server->socket()) : connect_tcp(h.server->port()));
    c.send(curl_post("/v1/rig/estop", h.server->port()));
    EXPECT_EQ(c.status(std::chrono::seconds(1)), 200) << (socket ? "socket" : "tcp");
    EXPECT_TRUE(estopped(*h.engine));
    Connection clear(socket ? connect_unix(h.server->socket()) : connect_tcp(h.server->port()));
    clear.send(curl_post("/v1/rig/clear", h.server->port()));
    EXPECT_EQ(clear.status(std::chrono::seconds(5)), 200);
    EXPECT_FALSE(estopped(*h.engine));
  }
  // Every POST route reads the bodiless request as one without a body: an answer of its own,
  // never httplib's bad_http after its read timeout.
  for (const auto& r : ApiServer::routes()) {
    if (r.method != "POST") continue;
    std::string path = r.path;
    if (const auto at = path.find("{id}"); at != std::string::npos) path.replace(at, 4, "scan-0404");
    for (const bool socket : {false, true}) {
      Connection raw(socket ? connect_unix(h.server->socket()) : connect_tcp(h.server->port()));
      raw.send(curl_post(path, h.server->port()));
      // Before, httplib waited for a body until its read timeout and answered 400 bad_http.
      const auto [status, text] = raw.reply(std::chrono::seconds(30));
      EXPECT_GT(status, 0) << path << ": no answer";
      EXPECT_FALSE(Contains(text, "bad_http")) << path << ": " << text;
    }
    h.engine->clear();
  }
}

TEST(ApiConnections, AnEstopGetsThroughWhenSlowClientsAndStreamsHoldEveryWorker) {
  for (const bool socket : {false, true}) {
    Harness h(patient_config());  // each its own: a stream ends on goniod's side only at its next write
    const char* via = socket ? "socket" : "tcp";
    Siege siege(h, patient_config(), socket);
    // The workers are all taken: an ordinary request waits.
    Connection status(socket ? connect_unix(h.server->socket()) : connect_tcp(h.server->port()));
    status.send("GET /v1/status HTTP/1.1\r\nHost: x\r\n\r\n");
    EXPECT_EQ(status.status(std::chrono::milliseconds(300)), 0) << via << ": the siege does not hold every worker";

    Connection estop(socket ? connect_unix(h.server->socket()) : connect_tcp(h.server->port()));
    const auto sent = Clock::now();
    estop.send(curl_post("/v1/rig/estop", h.server->port()));
    EXPECT_EQ(estop.status(std::chrono::seconds(5)), 200) << via;
    const double ms = std::chrono::duration<double, std::milli>(Clock::now() - sent).count();
    EXPECT_LT(ms, 100.0) << via << ": the e-stop took " << ms << " ms";
    EXPECT_TRUE(estopped(*h.engine)) << via << ": the e-stop did not reach the drives";

    siege.held.clear();  // the slow clients leave: the waiting request is served
    EXPECT_EQ(status.status(std::chrono::seconds(10)), 200) << via;
    for (auto& s : siege.streams) s->stop();
  }
}

TEST(ApiConnections, ARequestWhoseClientLeftWhileItWaitedNeverActs) {
  Harness h(patient_config());
  const std::string before = h.engine->rig_status();
  {
    Siege siege(h, patient_config(), false);
    // A jog, whole, waiting for a worker; its client goes away.
    Connection jog(connect_tcp(h.server->port()));
    const std::string body = R"({"axis": "turntable", "degrees": 20})";
    jog.send("POST /v1/rig/jog HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + kToken +
             "\r\nContent-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) + "\r\n\r\n" +
             body);
    // An e-stop abandoned before its head was whole.
    Connection estop(connect_tcp(h.server->port()));
    estop.send("POST /v1/rig/estop HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + kToken + "\r\n");
    jog.close();
    estop.close();
    // The rig cleared over the socket meanwhile; then the siege ends.
    Client local(h.unix_socket());
    EXPECT_EQ(local.post("/v1/rig/clear").status, 200);
  }
  // Once every worker is free again, nothing of what was abandoned acted.
  Client c(h.tcp());
  EXPECT_EQ(c.get("/v1/status").status, 200);
  EXPECT_FALSE(estopped(*h.engine));
  EXPECT_EQ(h.engine->rig_status(), before) << "the abandoned jog moved the turntable";
}

TEST(ApiConnections, SlowHeadsSlowBodiesAndTooManyConnectionsAreCutOff) {
  gdm::ApiConfig config = Harness::small_config();
  config.header_timeout_s = 0.3;
  config.min_body_rate = 1 << 20;
  config.max_connections = 6;
  config.max_client_connections = 4;
  Harness h(config);
  // A head that never ends: closed once its deadline has passed, without an answer.
  Connection slow_head(connect_tcp(h.server->port()));
  slow_head.send("GET /v1/sta");
  const auto t0 = Clock::now();
  EXPECT_EQ(slow_head.status(std::chrono::seconds(10)), -1);
  EXPECT_GE(std::chrono::duration<double>(Clock::now() - t0).count(), 0.25);
  slow_head.close();
  // A body that trickles: refused once it falls under min_body_rate, and the jog never done.
  const std::string before = h.engine->rig_status();
  Connection slow_body(connect_tcp(h.server->port()));
  slow_body.send("POST /v1/rig/jog HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + kToken +
                 "\r\nContent-Type: application/json\r\nContent-Length: 36\r\n\r\n{\"axis\"");
  const auto [status, text] = slow_body.reply(std::chrono::seconds(10));
  EXPECT_EQ(status, 400) << text;
  EXPECT_TRUE(Contains(text, "bad_http")) << text;
  slow_body.close();
  EXPECT_EQ(h.engine->rig_status(), before);
  // Four connections from one address are taken; a fifth is answered 503 and closed. (First
  // goniod's side of the two above has closed: a bounded poll.)
  ASSERT_TRUE(poll_until([&] { return h.server->load(true).connections == 0; }));
  std::vector<Connection> four;
  for (int k = 0; k < 4; ++k) {  // each answered once, so taken before the fifth comes, and kept alive
    four.emplace_back(connect_tcp(h.server->port()));
    four.back().send("GET /v1/openapi.json HTTP/1.1\r\nHost: x\r\n\r\n");
    ASSERT_EQ(four.back().status(std::chrono::seconds(5)), 200);
  }
  Connection fifth(connect_tcp(h.server->port()));
  const auto [refused, why] = fifth.reply(std::chrono::seconds(5));
  EXPECT_EQ(refused, 503) << why;
  EXPECT_TRUE(Contains(why, "too_many_connections")) << why;
  four.clear();
  Client c(h.tcp());
  EXPECT_EQ(c.get("/v1/status").status, 200);
}

// A burst of socket clients, faster than the accepting thread: every connect succeeds (a Unix
// socket refuses connections beyond its listen backlog at once, where TCP would retry).
TEST(ApiConnections, ABurstOfSocketClientsIsTakenWhole) {
  Harness h;
  std::vector<int> fds;
  int refused = 0;
  for (int k = 0; k < 100; ++k) {
    const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strncpy(a.sun_path, h.server->socket().c_str(), sizeof a.sun_path - 1);
    refused += ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0;
    fds.push_back(fd);
  }
  for (int fd : fds) ::close(fd);
  EXPECT_EQ(refused, 0);
  Client c(h.unix_socket());
  EXPECT_EQ(c.get("/v1/status").status, 200);
}

// Bodies over max_body_bytes (uploads) are read max_uploads at a time: with one, a second
// upload waits, unread, while the first is read, and is served once the first is done.
TEST(ApiConnections, LargeBodiesAreReadMaxUploadsAtATime) {
  gdm::ApiConfig config = patient_config();
  config.max_uploads = 1;
  Harness h(config);
  const std::string body(200 * 1024, 'x');  // over max_body_bytes (64 KiB)
  const std::string head =
      "POST /v1/scans HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + kToken +
      "\r\nContent-Type: multipart/form-data; boundary=b\r\nContent-Length: " + std::to_string(body.size()) +
      "\r\n\r\n";
  Connection first(connect_tcp(h.server->port()));
  first.send(head + body.substr(0, 1000));
  ASSERT_TRUE(poll_until([&] { return h.server->load(true).busy_workers == 1; }));
  Connection second(connect_tcp(h.server->port()));
  second.send(head + body);
  EXPECT_EQ(second.status(std::chrono::milliseconds(300)), 0) << "a second upload was read beside the first";
  EXPECT_EQ(h.server->load(true).busy_workers, 1);
  first.send(body.substr(1000));
  EXPECT_GT(first.status(std::chrono::seconds(10)), 0);  // refused (no parts), but read whole
  EXPECT_GT(second.status(std::chrono::seconds(10)), 0);
}

// A head goniod and httplib would end in different places (a bare LF blank line) or one that never
// ends, and a chunked body without end: each is cut off at its limit, nothing it asked is done,
// and goniod goes on answering.
TEST(ApiConnections, HeadsAndBodiesPastTheirLimitsAreCutOff) {
  Harness h;  // max_body_bytes 64 KiB, max_mesh_bytes 1 MiB
  {
    Connection c(connect_tcp(h.server->port()));
    std::string head = "POST /v1/rig/estop HTTP/1.1\r\nAuthorization: Bearer " + kToken + "\r\n\n";
    for (int k = 0; k < 12000; ++k) head += "X-Padding: aaaa\r\n";  // 200 KiB of header lines, no blank CRLF line
    ::send(c.fd, head.data(), head.size(), MSG_NOSIGNAL);
    EXPECT_EQ(c.status(std::chrono::seconds(10)), 431);
  }
  EXPECT_FALSE(estopped(*h.engine)) << "an e-stop whose head never ended acted";
  {
    Connection c(connect_tcp(h.server->port()));
    c.send("POST /v1/rig/jog HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + kToken +
           "\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n");
    const std::string chunk = "10000\r\n" + std::string(0x10000, ' ') + "\r\n";  // 64 KiB a chunk
    std::size_t sent = 0;
    for (int k = 0; k < 256; ++k) {  // 16 MiB, past max_body_bytes + max_mesh_bytes and any socket buffer
      const ssize_t n = ::send(c.fd, chunk.data(), chunk.size(), MSG_NOSIGNAL);
      if (n <= 0) break;
      sent += static_cast<std::size_t>(n);
    }
    EXPECT_LT(sent, 256 * chunk.size()) << "goniod read a chunked body past every limit";
  }
  Client c(h.tcp());
  EXPECT_EQ(c.get("/v1/status").status, 200);
}

}  // namespace
}  // namespace gonio::api::test
