#include "connections.h"

#include "gonio/base/log.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <openssl/err.h>
#include <openssl/pem.h>
#include <openssl/ssl.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

namespace gonio::api {

namespace {

using Clock = std::chrono::steady_clock;
constexpr std::size_t kMaxHead = 64 << 10;         // a request line and headers past this are refused (431)
constexpr auto kLinger = std::chrono::seconds(2);  // a closing connection drains the client's bytes this long
constexpr std::size_t kMaxLingerBytes = 64 << 20;  // or this much

int millis_until(Clock::time_point t) {
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(t - Clock::now()).count();
  return static_cast<int>(std::clamp<long long>(ms, 0, 1 << 30));
}

int millis(double seconds) {
  return static_cast<int>(std::max(0.0, seconds) * 1000.0);
}

bool wait_for(int fd, short events, int timeout_ms) {
  pollfd p{fd, events, 0};
  for (;;) {
    const int r = ::poll(&p, 1, timeout_ms);
    if (r < 0 && errno == EINTR) continue;
    return r > 0;
  }
}

// The peer has closed its side or reset the connection, whatever it sent before.
bool peer_gone(int fd) {
  pollfd p{fd, POLLRDHUP, 0};
  return ::poll(&p, 1, 0) > 0 && (p.revents & (POLLRDHUP | POLLHUP | POLLERR));
}

// An address and port from a socket address; "" and 0 for a Unix socket.
void address_of(const sockaddr_storage& a, std::string& ip, int& port) {
  char text[INET6_ADDRSTRLEN] = "";
  ip.clear();
  port = 0;
  if (a.ss_family == AF_INET) {
    const auto& v4 = reinterpret_cast<const sockaddr_in&>(a);
    if (inet_ntop(AF_INET, &v4.sin_addr, text, sizeof text)) ip = text;
    port = ntohs(v4.sin_port);
  } else if (a.ss_family == AF_INET6) {
    const auto& v6 = reinterpret_cast<const sockaddr_in6&>(a);
    if (inet_ntop(AF_INET6, &v6.sin6_addr, text, sizeof text)) ip = text;
    port = ntohs(v6.sin6_port);
  }
}

// A whole reply on a connection goniod will not serve.
std::string refusal(int status, const char* reason, const std::string& code, const std::string& message) {
  const std::string body = R"({"error": {"code": ")" + code + R"(", "message": ")" + message + R"("}})";
  return "HTTP/1.1 " + std::to_string(status) + " " + reason +
         "\r\nContent-Type: application/json\r\nConnection: close\r\nContent-Length: " + std::to_string(body.size()) +
         "\r\n\r\n" + body;
}

// Sent on a plain connection without waiting.
void refuse(int fd, int status, const char* reason, const std::string& code, const std::string& message) {
  const std::string reply = refusal(status, reason, code, message);
  [[maybe_unused]] const ssize_t sent = ::send(fd, reply.data(), reply.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
}

// A connection's bytes for httplib: first what the gate read ahead (the head, perhaps more),
// then the socket, each wait bounded, a body held to the minimum rate.
class ConnectionStream final : public httplib::Stream {
 public:
  ConnectionStream(int fd, const ConnectionLimits& l) : fd_(fd), limits_(l) {}
  ~ConnectionStream() override {
    if (ssl_) {
      if (!tls_failed_) SSL_shutdown(ssl_);  // one close_notify, not waited on; none after a fatal error
      SSL_free(ssl_);
      ERR_clear_error();
    }
  }

  // Speaks TLS from here on: the handshake, done by `deadline`. False where it fails (a client
  // that is not TLS, one that does not trust the certificate, or no handshake in time).
  bool accept_tls(SSL_CTX* ctx, Clock::time_point deadline) {
    ssl_ = SSL_new(ctx);
    const int flags = ::fcntl(fd_, F_GETFL);
    if (!ssl_ || flags < 0 || ::fcntl(fd_, F_SETFL, flags | O_NONBLOCK) != 0 || SSL_set_fd(ssl_, fd_) != 1)
      return false;
    const bool done = tls_io([&] { return SSL_accept(ssl_); }, deadline) > 0;
    ERR_clear_error();  // what a failed handshake left is this connection's alone
    return done;
  }

  enum class Head { complete, closed, timed_out, too_large };

  // Reads until the buffer holds a whole request head, by `deadline`. Leading blank lines are
  // dropped (RFC 9112 §2.2).
  Head read_head(Clock::time_point deadline) {
    buf_.erase(0, pos_);
    pos_ = 0;
    for (;;) {
      buf_.erase(0, std::min(buf_.find_first_not_of("\r\n"), buf_.size()));
      if (const std::size_t end = head_end(); end != std::string::npos) {
        head_ = end;
        return Head::complete;
      }
      if (buf_.size() > kMaxHead) return Head::too_large;
      char chunk[4096];
      ssize_t r;
      if (ssl_) {
        r = tls_io([&] { return SSL_read(ssl_, chunk, sizeof chunk); }, deadline);
        if (r == kTimedOut) return Head::timed_out;
      } else {
        const int wait = millis_until(deadline);
        if (wait <= 0 || !wait_for(fd_, POLLIN, wait)) return Head::timed_out;
        r = ::recv(fd_, chunk, sizeof chunk, 0);
        if (r < 0 && errno == EINTR) continue;
      }
      if (r <= 0) return Head::closed;
      buf_.append(chunk, static_cast<std::size_t>(r));
    }
  }
  std::string_view head() const { return std::string_view(buf_).substr(0, head_); }

  // A request without Content-Length or Transfer-Encoding has no body (RFC 9112 §6.3): said so
  // in so many words, since httplib would otherwise read a POST's body until the connection ends.
  void declare_empty_body() {
    const std::size_t blank = head_ - 2;  // the CRLF line that ends the head
    static const std::string line = "Content-Length: 0\r\n";
    buf_.insert(blank, line);
    head_ += line.size();
  }

  // `cap`: the bytes one request may bring, head included (httplib bounds no chunked body).
  void begin_body(std::size_t cap) {
    body_started_ = Clock::now();
    body_bytes_ = 0;
    taken_ = 0;
    cap_ = cap;
    slow_ = over_ = false;
  }
  bool slow() const { return slow_; }
  // Whether httplib left part of a stated body unread (a refusal by its length): what follows on
  // the connection is the rest of it, not a request.
  bool left_body_unread(const RequestHead& h) const { return !h.chunked && taken_ < head_ + h.content_length; }
  std::size_t unread_body(const RequestHead& h) const { return head_ + h.content_length - taken_; }
  bool over() const { return over_; }
  bool wait_request(double seconds) const { return buffered() || wait_for(fd_, POLLIN, millis(seconds)); }

  bool is_readable() const override { return buffered() || wait_for(fd_, POLLIN, millis(limits_.timeout_s)); }
  bool is_writable() const override { return wait_for(fd_, POLLOUT, millis(limits_.timeout_s)) && !peer_gone(fd_); }
  ssize_t read(char* ptr, size_t size) override {
    if (taken_ >= cap_) {
      over_ = true;
      return -1;
    }
    size = std::min(size, cap_ - taken_);
    if (pos_ < buf_.size()) {
      const std::size_t n = std::min(size, buf_.size() - pos_);
      std::memcpy(ptr, buf_.data() + pos_, n);
      pos_ += n;
      taken_ += n;
      return static_cast<ssize_t>(n);
    }
    const double elapsed = std::chrono::duration<double>(Clock::now() - body_started_).count();
    if (elapsed > limits_.header_timeout_s && static_cast<double>(body_bytes_) < limits_.min_body_rate * elapsed) {
      slow_ = true;
      return -1;
    }
    ssize_t r;
    if (ssl_) {
      r = tls_io([&] { return SSL_read(ssl_, ptr, static_cast<int>(std::min<size_t>(size, 1 << 30))); },
                 after(limits_.timeout_s));
    } else {
      if (!wait_for(fd_, POLLIN, millis(limits_.timeout_s))) return -1;
      do r = ::recv(fd_, ptr, size, 0);
      while (r < 0 && errno == EINTR);
    }
    if (r > 0) {
      body_bytes_ += static_cast<std::size_t>(r);
      taken_ += static_cast<std::size_t>(r);
    }
    return r;
  }
  ssize_t write(const char* ptr, size_t size) override {
    if (ssl_) {
      const ssize_t r = tls_io([&] { return SSL_write(ssl_, ptr, static_cast<int>(std::min<size_t>(size, 1 << 30))); },
                               after(limits_.timeout_s));
      return r > 0 ? r : -1;
    }
    if (!wait_for(fd_, POLLOUT, millis(limits_.timeout_s))) return -1;
    ssize_t r;
    do r = ::send(fd_, ptr, size, MSG_NOSIGNAL);
    while (r < 0 && errno == EINTR);
    return r;
  }
  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    sockaddr_storage a{};
    socklen_t n = sizeof a;
    if (::getpeername(fd_, reinterpret_cast<sockaddr*>(&a), &n) == 0) address_of(a, ip, port);
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    sockaddr_storage a{};
    socklen_t n = sizeof a;
    if (::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &n) == 0) address_of(a, ip, port);
  }
  socket_t socket() const override { return fd_; }

 private:
  // One past the line that ends the head in buf_ (a line that is CRLF alone, where httplib ends
  // it too: a bare LF line it skips, and so does this), or npos.
  std::size_t head_end() const {
    const std::size_t at = buf_.find("\n\r\n");
    return at == std::string::npos ? at : at + 3;
  }

  static constexpr ssize_t kTimedOut = -2;
  static Clock::time_point after(double seconds) {
    return Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  }
  bool buffered() const { return pos_ < buf_.size() || (ssl_ && SSL_pending(ssl_) > 0); }

  // One OpenSSL call on the non-blocking socket, retried as it asks, by `deadline`: what it
  // returns where positive; 0 where the peer closed; -1 on an error; kTimedOut.
  template <class Op>
  ssize_t tls_io(Op op, Clock::time_point deadline) {
    for (;;) {
      ERR_clear_error();  // SSL_get_error reads the queue: only this call's errors may be on it
      const int r = op();
      if (r > 0) return r;
      const int e = SSL_get_error(ssl_, r);
      if (e == SSL_ERROR_ZERO_RETURN) return 0;
      if (e != SSL_ERROR_WANT_READ && e != SSL_ERROR_WANT_WRITE) {
        tls_failed_ = true;
        return -1;
      }
      const int wait = millis_until(deadline);
      if (wait <= 0 || !wait_for(fd_, e == SSL_ERROR_WANT_READ ? POLLIN : POLLOUT, wait)) return kTimedOut;
    }
  }

  int fd_;
  SSL* ssl_ = nullptr;
  bool tls_failed_ = false;  // a fatal TLS error: no close_notify may follow
  const ConnectionLimits& limits_;
  std::string buf_;
  std::size_t pos_ = 0;   // what httplib has read of buf_
  std::size_t head_ = 0;  // the head's length in buf_
  Clock::time_point body_started_ = Clock::now();
  std::size_t body_bytes_ = 0;       // from the socket since begin_body
  std::size_t taken_ = 0, cap_ = 0;  // handed to httplib since begin_body, and the most it may have
  bool slow_ = false, over_ = false;
};

}  // namespace

std::optional<RequestHead> parse_request_head(std::string_view head) {
  const std::size_t eol = head.find('\n');
  std::string_view line = head.substr(0, eol);
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  const std::size_t sp1 = line.find(' '), sp2 = line.rfind(' ');
  if (sp1 == std::string_view::npos || sp2 == sp1 || sp1 == 0) return std::nullopt;
  RequestHead h;
  h.method = line.substr(0, sp1);
  const std::string_view target = line.substr(sp1 + 1, sp2 - sp1 - 1);
  h.path = target.substr(0, target.find('?'));
  for (std::size_t at = eol; at != std::string_view::npos && at + 1 < head.size(); at = head.find('\n', at + 1)) {
    const std::string_view line_at = head.substr(at + 1, head.find('\n', at + 1) - at - 1);
    const std::size_t colon = line_at.find(':');
    if (colon == std::string_view::npos) continue;  // not a field
    std::string_view field = line_at.substr(0, colon);
    std::string name(field);
    for (auto& ch : name) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    if (name == "transfer-encoding") h.has_length = h.chunked = true;
    if (name == "content-length") {
      h.has_length = true;
      // The largest given: a body two lengths disagree on is taken at its largest.
      h.content_length = std::max<std::size_t>(
          h.content_length, std::strtoull(std::string(line_at.substr(colon + 1)).c_str(), nullptr, 10));
    }
  }
  return h;
}

bool is_estop(const RequestHead& h) {
  return h.method == "POST" && h.path == "/v1/rig/estop";
}

namespace {
thread_local Peer this_peer;
}  // namespace

const Peer& current_peer() {
  return this_peer;
}

TlsContext::TlsContext(const std::filesystem::path& cert, const std::filesystem::path& key) {
  // OpenSSL's reason for the first error on its queue, which is then emptied.
  auto why = [] {
    char text[256] = "unknown error";
    if (const unsigned long e = ERR_get_error()) ERR_error_string_n(e, text, sizeof text);
    ERR_clear_error();
    return std::string(text);
  };
  SSL_CTX* ctx = SSL_CTX_new(TLS_server_method());
  if (!ctx) throw std::runtime_error("TLS: " + why());
  ctx_ = ctx;
  SSL_CTX_set_min_proto_version(ctx, TLS1_2_VERSION);
  SSL_CTX_set_mode(ctx, SSL_MODE_ENABLE_PARTIAL_WRITE | SSL_MODE_ACCEPT_MOVING_WRITE_BUFFER);
  SSL_CTX_set_options(ctx, SSL_OP_NO_RENEGOTIATION);
  if (SSL_CTX_use_certificate_chain_file(ctx, cert.c_str()) != 1) {
    SSL_CTX_free(ctx);
    throw std::runtime_error("[api] tls_cert '" + cert.string() +
                             "' is not a PEM certificate goniod can read: " + why());
  }
  EVP_PKEY* pkey = nullptr;
  if (FILE* f = std::fopen(key.c_str(), "r")) {
    pkey = PEM_read_PrivateKey(f, nullptr, nullptr, nullptr);
    std::fclose(f);
  }
  if (!pkey) {
    SSL_CTX_free(ctx);
    throw std::runtime_error("[api] tls_key '" + key.string() + "' is not a PEM private key goniod can read: " + why());
  }
  const bool pair = X509_check_private_key(SSL_CTX_get0_certificate(ctx), pkey) == 1;
  const bool used = pair && SSL_CTX_use_PrivateKey(ctx, pkey) == 1;
  EVP_PKEY_free(pkey);
  if (!used) {
    SSL_CTX_free(ctx);
    throw std::runtime_error("[api] tls_key '" + key.string() + "' is not the key of the certificate '" +
                             cert.string() + "'");
  }
  ERR_clear_error();
}

TlsContext::~TlsContext() {
  SSL_CTX_free(static_cast<SSL_CTX*>(ctx_));
}

struct GuardedServer::Gate {
  ConnectionLimits limits;
  std::mutex mutex;  // guards what follows
  std::condition_variable changed;
  std::set<int> open;                     // connections' sockets, shut down at stop
  std::set<int> lingering;                // closing sockets draining their client's bytes, cut at stop
  std::map<std::string, int> per_client;  // open connections by address
  int busy = 0;                           // workers serving a request
  int large = 0;                          // of those, reading a large body
  bool stopping = false;
  std::atomic<long> refused{0}, head_timeouts{0}, slow_bodies{0}, abandoned{0}, failed_handshakes{0};

  explicit Gate(ConnectionLimits l) : limits(l) {}

  bool admit(int fd, const std::string& client) {
    std::lock_guard lock(mutex);
    if (stopping || static_cast<int>(open.size()) >= limits.max_connections ||
        per_client[client] >= limits.max_per_client) {
      if (per_client[client] == 0) per_client.erase(client);
      return false;
    }
    open.insert(fd);
    ++per_client[client];
    return true;
  }
  void leave(int fd, const std::string& client) {
    std::lock_guard lock(mutex);
    open.erase(fd);
    if (--per_client[client] == 0) per_client.erase(client);
  }

  // A worker for one request, waited for while the client is there; false: stopping, or the
  // client left before one was free (what it asked is then never done).
  bool acquire(int fd, bool large_body) {
    std::unique_lock lock(mutex);
    bool waited = false;
    auto full = [&] { return busy >= limits.workers || (large_body && large >= limits.max_large_bodies); };
    // The client's leaving wakes nobody: it is looked for every 100 ms, and once more at the end.
    while (!stopping && full() && !(waited && peer_gone(fd))) {
      waited = true;
      changed.wait_for(lock, std::chrono::milliseconds(100));
    }
    if (stopping) return false;
    if (waited && peer_gone(fd)) {
      ++abandoned;
      return false;
    }
    ++busy;
    large += large_body;
    return true;
  }
  void release(bool large_body) {
    {
      std::lock_guard lock(mutex);
      --busy;
      large -= large_body;
    }
    changed.notify_all();
  }
};

namespace {

// A thread per connection, from accept; shutdown() wakes every connection and joins them. Only
// the accepting thread calls either, so the list needs no lock. Joined, not detached: a thread's
// end happens before anything that reuses what it had (its stack, its socket's number).
class ConnectionThreads final : public httplib::TaskQueue {
 public:
  explicit ConnectionThreads(std::shared_ptr<GuardedServer::Gate> g) : gate_(std::move(g)) {}

  void enqueue(std::function<void()> fn) override {
    reap();
    auto done = std::make_shared<std::atomic<bool>>(false);
    auto run = [fn = std::move(fn), done] {
      try {
        fn();
      } catch (
          const std::exception& e) {  // httplib reading a request (out of memory, a bad length): the connection ends
        base::logger("api")->error("a connection ended on an error: {}", e.what());
      }
      *done = true;
    };
    try {
      running_.push_back({std::thread(run), done});
    } catch (const std::system_error&) {  // no thread to be had: served on the accepting one
      run();
    }
  }
  void on_idle() override { reap(); }
  void shutdown() override {
    {
      std::lock_guard lock(gate_->mutex);
      gate_->stopping = true;
      for (int fd : gate_->open) ::shutdown(fd, SHUT_RDWR);
      for (int fd : gate_->lingering) ::shutdown(fd, SHUT_RD);
    }
    gate_->changed.notify_all();
    for (auto& r : running_) r.thread.join();
    running_.clear();
  }

 private:
  struct Running {
    std::thread thread;
    std::shared_ptr<std::atomic<bool>> done;
  };
  // Joins the connections that have ended.
  void reap() {
    std::erase_if(running_, [](Running& r) {
      if (!*r.done) return false;
      r.thread.join();
      return true;
    });
  }

  std::shared_ptr<GuardedServer::Gate> gate_;
  std::vector<Running> running_;
};

}  // namespace

GuardedServer::GuardedServer(ConnectionLimits limits) : gate_(std::make_shared<Gate>(limits)) {
  new_task_queue = [g = gate_] { return new ConnectionThreads(g); };
}

GuardedServer::~GuardedServer() = default;

void GuardedServer::use_tls(std::shared_ptr<TlsContext> tls) {
  tls_ = std::move(tls);
}

void GuardedServer::halt() {
  const socket_t s = svr_sock_.exchange(INVALID_SOCKET);
  if (s == INVALID_SOCKET) return;
  ::shutdown(s, SHUT_RDWR);
  ::close(s);
}

bool GuardedServer::widen_backlog() {
  return ::listen(svr_sock_, SOMAXCONN) == 0;
}

GuardedServer::Counts GuardedServer::counts() const {
  std::lock_guard lock(gate_->mutex);
  return {static_cast<int>(gate_->open.size()),
          gate_->busy,
          gate_->refused,
          gate_->head_timeouts,
          gate_->slow_bodies,
          gate_->abandoned,
          gate_->failed_handshakes};
}

bool GuardedServer::process_and_close_socket(socket_t sock) {
  Gate& g = *gate_;
  const ConnectionLimits& l = g.limits;
  const Clock::time_point accepted = Clock::now();
  struct Close {  // last, whatever httplib throws: after the gate has let the socket go
    Gate& g;
    int fd;
    std::size_t linger = 0;  // bytes of a body refused unread, still to come from the client
    ~Close() {
      if (linger == 0) {
        ::shutdown(fd, SHUT_RDWR);
        ::close(fd);
        return;
      }
      // A lingering close (RFC 9112 §9.6): the rest of a body refused by its stated length is
      // read and dropped, for a while, so that its reply is not lost to a reset. Stopping cuts
      // it short.
      ::shutdown(fd, SHUT_WR);
      {
        std::lock_guard lock(g.mutex);
        if (g.stopping) ::shutdown(fd, SHUT_RD);
        g.lingering.insert(fd);
      }
      const auto until = Clock::now() + kLinger;
      char scratch[16384];
      for (std::size_t drained = 0; drained < std::min(linger, kMaxLingerBytes);) {
        const int wait = millis_until(until);
        if (wait <= 0 || !wait_for(fd, POLLIN, wait)) break;
        const ssize_t r = ::recv(fd, scratch, sizeof scratch, MSG_DONTWAIT);
        if (r < 0 && (errno == EINTR || errno == EAGAIN)) continue;
        if (r <= 0) break;  // the client has closed its side, or reset
        drained += static_cast<std::size_t>(r);
      }
      {
        std::lock_guard lock(g.mutex);
        g.lingering.erase(fd);
      }
      ::close(fd);
    }
  } close_at_end{g, sock};
  ConnectionStream stream(sock, l);
  std::string client;
  int port = 0;
  stream.get_remote_ip_and_port(client, port);
  this_peer = {client.empty(), -1, client};
  if (client.empty()) {
    client = "local";
    ucred cred{};
    socklen_t n = sizeof cred;
    if (::getsockopt(sock, SOL_SOCKET, SO_PEERCRED, &cred, &n) == 0) this_peer.uid = static_cast<int>(cred.uid);
  }
  bool ret = false;
  if (!g.admit(sock, client)) {
    ++g.refused;
    if (!tls_)  // a TLS client would take a plain reply for a broken handshake: it is closed instead
      refuse(sock, 503, "Service Unavailable", "too_many_connections",
             "goniod has as many connections open as it takes ([api] max_connections, max_client_connections)");
  } else if (tls_ && !stream.accept_tls(static_cast<SSL_CTX*>(tls_->native()),
                                        accepted + std::chrono::duration_cast<Clock::duration>(
                                                       std::chrono::duration<double>(l.header_timeout_s)))) {
    g.leave(sock, client);
    ++g.failed_handshakes;
  } else {
    struct Leave {
      Gate& g;
      int fd;
      const std::string& client;
      ~Leave() { g.leave(fd, client); }
    } leave{g, sock, client};
    for (int n = 0; n < l.keep_alive_max && svr_sock_ != INVALID_SOCKET; ++n) {
      Clock::time_point deadline =
          accepted + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(l.header_timeout_s));
      if (n > 0) {
        if (!stream.wait_request(l.keep_alive_s)) break;
        deadline = Clock::now() +
                   std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(l.header_timeout_s));
      }
      const ConnectionStream::Head got = stream.read_head(deadline);
      if (got == ConnectionStream::Head::timed_out) ++g.head_timeouts;
      if (got == ConnectionStream::Head::too_large) {
        const std::string reply = refusal(431, "Request Header Fields Too Large", "head_too_large",
                                          "the request's line and headers are over 64 KiB");
        [[maybe_unused]] const ssize_t sent = stream.write(reply.data(), reply.size());
      }
      if (got != ConnectionStream::Head::complete) break;
      const std::optional<RequestHead> head = parse_request_head(stream.head());
      if (head && !head->has_length) stream.declare_empty_body();
      const bool large = head && (head->chunked || head->content_length > l.large_body_bytes);
      const bool worker = !(head && is_estop(*head) && !large);  // an e-stop brings no body worth a wait
      if (worker && !g.acquire(sock, large)) break;
      struct Release {  // the worker goes back whatever httplib throws
        Gate& g;
        bool worker, large;
        ~Release() {
          if (worker) g.release(large);
        }
      } release{g, worker, large};
      stream.begin_body(stream.head().size() + l.max_request_body);
      bool closed = false;
      ret = process_request(stream, n + 1 == l.keep_alive_max, closed, nullptr);
      if (stream.slow()) ++g.slow_bodies;
      if (stream.over()) break;
      if (!ret || closed) break;
      if (head && stream.left_body_unread(*head)) {
        close_at_end.linger = stream.unread_body(*head);
        break;
      }
    }
  }
  return ret;
}

}  // namespace gonio::api
