#pragma once
// How goniod's listeners take connections, under cpp-httplib's request handling: a thread per
// connection from accept, a request head that must arrive whole within a deadline, a body that
// must keep a minimum rate, and then one of the listener's workers — except for the e-stop,
// which never waits for a worker. So slow clients and event streams, however many, cannot keep
// an e-stop from being read and served (docs/api.md, "Connections, and what the e-stop is guaranteed").
//
// Private to gonio::api: it includes httplib.h.

#include <chrono>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include <httplib.h>

namespace gonio::api {

struct ConnectionLimits {
  int workers = 32;               // requests served at once ([api] threads); an event stream holds one
  int max_connections = 256;      // connections open at once; more are answered 503 and closed
  int max_per_client = 128;       // connections open at once from one address (the socket is one client)
  double header_timeout_s = 2.0;  // from accept, or from a kept-alive request's first byte, to its head's end
  double min_body_rate = 16384;   // bytes/s a body must average once header_timeout_s of it has passed
  double timeout_s = 5.0;         // one read or write waiting
  double keep_alive_s = 5.0;      // a kept-alive connection waiting for its next request
  int keep_alive_max = 100;       // requests on one connection
  // Bodies over large_body_bytes (mesh uploads; chunked bodies, whose size is unknown) are read
  // max_large_bodies at a time: each is held in memory whole while it is read and parsed.
  std::size_t large_body_bytes = 1 << 20;
  int max_large_bodies = 2;
  // The most one request's body may bring, chunked or not (httplib bounds only a stated length).
  std::size_t max_request_body = (65 << 20) + (64 << 10);
};

// The request line of a head, as far as the gate needs it.
struct RequestHead {
  std::string method;
  std::string path;         // without the query
  bool has_length = false;  // Content-Length or Transfer-Encoding given
  bool chunked = false;     // Transfer-Encoding given
  std::size_t content_length = 0;
};

// Parses the request line and the header names of `head` (up to and including its blank line);
// nullopt where the request line is not "METHOD TARGET VERSION".
std::optional<RequestHead> parse_request_head(std::string_view head);

// Whether a request is the e-stop, which no worker limit holds back.
bool is_estop(const RequestHead& h);

// Who is on the other end of the connection whose request this thread serves: httplib hands a
// route no socket, and each connection is served on a thread of its own.
struct Peer {
  bool local = false;  // the Unix socket
  int uid = -1;        // the socket's peer (SO_PEERCRED); -1 over TCP
  std::string address;
};
const Peer& current_peer();

// TLS for a listener: the certificate chain and private key (PEM). Throws std::runtime_error
// naming the file where either cannot be read or they are not a pair.
class TlsContext {
 public:
  TlsContext(const std::filesystem::path& cert, const std::filesystem::path& key);
  ~TlsContext();
  TlsContext(const TlsContext&) = delete;
  TlsContext& operator=(const TlsContext&) = delete;
  void* native() const { return ctx_; }  // SSL_CTX*: no OpenSSL header here

 private:
  void* ctx_ = nullptr;
};

class GuardedServer : public httplib::Server {
 public:
  explicit GuardedServer(ConnectionLimits limits);
  ~GuardedServer() override;
  GuardedServer(const GuardedServer&) = delete;
  GuardedServer& operator=(const GuardedServer&) = delete;

  // Every connection speaks TLS from its first byte (a handshake within header_timeout_s);
  // before listening.
  void use_tls(std::shared_ptr<TlsContext> tls);

  // Stops listening, from any thread, whether or not listen_after_bind has begun (httplib's
  // stop() does nothing before it has, and a listener then waits in accept for ever).
  void halt();

  // httplib listens with a backlog of 5: a burst of clients beyond it, while the accepting
  // thread is slow, finds a Unix socket refusing them (TCP's retries hide it). After binding.
  bool widen_backlog();

  // Now: connections open, workers serving. Since start: connections refused at the limits,
  // heads that missed their deadline, bodies under the minimum rate, requests dropped because
  // their client left while they waited for a worker.
  struct Counts {
    int open = 0, busy = 0;
    long refused = 0, head_timeouts = 0, slow_bodies = 0, abandoned = 0, failed_handshakes = 0;
  };
  Counts counts() const;

  struct Gate;  // what the connection threads share

 private:
  bool process_and_close_socket(socket_t sock) override;
  std::shared_ptr<Gate> gate_;
  std::shared_ptr<TlsContext> tls_;
};

}  // namespace gonio::api
