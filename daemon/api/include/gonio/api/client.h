#pragma once
// A client of goniod's API (gonioctl, the tests): one request at a time over TCP or the Unix
// socket, and the event stream.

#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

namespace gonio::api {

// No answer from goniod (nothing listens, the connection broke, a timeout); what() says which.
class TransportError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct Endpoint {
  std::filesystem::path socket;  // non-empty: the Unix socket, else TCP host:port
  std::string host = "127.0.0.1";
  int port = 7341;
  bool tls = false;                 // TCP over TLS (https): the server's certificate and name verified
  std::filesystem::path ca_file;    // with tls: the CA certificates to trust (PEM); empty: the system's
  std::string token;                // sent as a bearer token where non-empty
  bool insecure_plaintext = false;  // send the token over plain TCP to an address off loopback
  double timeout_s = 30.0;          // reading a reply (an event stream sends a comment every 10 s)
};

struct Reply {
  int status = 0;
  std::string body, content_type;
  std::multimap<std::string, std::string> headers;
  // The body as JSON (null where it is not JSON).
  nlohmann::json json() const;
  // "code: message" of an error body, or the status where the body holds none.
  std::string error() const;
};

// `text` as one value of a URL's query (percent-encoded, RFC 3986 unreserved kept).
std::string query_escaped(std::string_view text);

struct SseEvent {
  std::string id, type = "message", data;
};

// Splits a text/event-stream into events (the WHATWG rules goniod's stream needs: id, event,
// data lines; comments; a blank line ends an event).
class SseParser {
 public:
  // Returns false once `on_event` does (the caller stops reading).
  bool feed(std::string_view chunk, const std::function<bool(const SseEvent&)>& on_event);

 private:
  std::string line_;
  SseEvent event_;
  bool has_data_ = false;
};

class Client {
 public:
  explicit Client(Endpoint endpoint);
  ~Client();
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  Reply get(const std::string& path);
  // `headers`: more of them (an Idempotency-Key).
  Reply post(const std::string& path, const std::string& body = {},
             const std::string& content_type = "application/json",
             const std::map<std::string, std::string>& headers = {});
  Reply del(const std::string& path);
  // GET /v1/events until `on_event` returns false (or the stream ends). `last_event_id` empty:
  // the stream begins with a snapshot. Throws TransportError; returns the reply's status.
  int follow(const std::string& last_event_id, const std::function<bool(const SseEvent&)>& on_event);
  // From another thread: ends a request in progress (follow returns), closing its connection.
  void cancel();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gonio::api
