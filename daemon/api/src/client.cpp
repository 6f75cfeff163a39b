#include "gonio/api/client.h"

#include "gonio/daemon/daemon_config.h"

#include <sys/socket.h>

#include <atomic>
#include <cctype>
#include <cmath>

#include <httplib.h>
#include <openssl/x509.h>

namespace gonio::api {

nlohmann::json Reply::json() const {
  return nlohmann::json::parse(body, nullptr, false);  // discarded (null) where not JSON
}

std::string Reply::error() const {
  const nlohmann::json j = json();
  if (j.is_object() && j.contains("error") && j["error"].is_object())
    return j["error"].value("code", "") + ": " + j["error"].value("message", "");
  return "HTTP " + std::to_string(status);
}

std::string query_escaped(std::string_view text) {
  static const char* hex = "0123456789ABCDEF";
  std::string out;
  for (const char ch : text) {
    const auto c = static_cast<unsigned char>(ch);
    if (std::isalnum(c) || c == '-' || c == '.' || c == '_' || c == '~') {
      out += ch;
    } else {
      out += '%';
      out += hex[c >> 4];
      out += hex[c & 15];
    }
  }
  return out;
}

bool SseParser::feed(std::string_view chunk, const std::function<bool(const SseEvent&)>& on_event) {
  for (char ch : chunk) {
    if (ch != '\n') {
      line_ += ch;
      continue;
    }
    if (!line_.empty() && line_.back() == '\r') line_.pop_back();
    if (line_.empty()) {
      if (has_data_ || !event_.id.empty()) {
        if (!on_event(event_)) return false;
      }
      event_ = SseEvent{};
      has_data_ = false;
    } else if (line_[0] != ':') {
      const std::size_t colon = line_.find(':');
      const std::string field = line_.substr(0, colon);
      std::string value = colon == std::string::npos ? "" : line_.substr(colon + 1);
      if (!value.empty() && value[0] == ' ') value.erase(0, 1);
      if (field == "id")
        event_.id = value;
      else if (field == "event")
        event_.type = value;
      else if (field == "data") {
        event_.data += (has_data_ ? "\n" : "") + value;
        has_data_ = true;
      }
    }
    line_.clear();
  }
  return true;
}

struct Client::Impl {
  Endpoint e;
  httplib::Client http;
  std::atomic<bool> cancelled{false};
  explicit Impl(Endpoint ep) : e(std::move(ep)), http(base_url(e)) {
    if (e.socket.empty() && !e.tls && !e.token.empty() && !e.insecure_plaintext && !daemon::is_loopback(e.host))
      throw TransportError("the token would cross the network to " + e.host +
                           " in plain text: use TLS (--tls, --ca-file), or say --insecure-plaintext");
    if (!e.socket.empty()) http.set_address_family(AF_UNIX);
    if (e.socket.empty() && e.tls) {
      if (!e.ca_file.empty()) http.set_ca_cert_path(e.ca_file.string());
      http.enable_server_certificate_verification(true);  // the certificate, and that it names e.host
    }
    const auto t = std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::duration<double>(e.timeout_s));
    http.set_read_timeout(t);
    http.set_write_timeout(t);
    http.set_connection_timeout(std::chrono::seconds(5));
    http.set_keep_alive(true);
    http.set_tcp_nodelay(true);
  }
  static httplib::Client base_url(const Endpoint& e) {
    if (!e.socket.empty()) return httplib::Client(e.socket.string(), 80);
    if (!e.tls) return httplib::Client(e.host, e.port);
    const std::string host = e.host.find(':') != std::string::npos ? "[" + e.host + "]" : e.host;
    return httplib::Client("https://" + host + ":" + std::to_string(e.port));
  }
  httplib::Headers headers() const {
    httplib::Headers h;
    if (!e.token.empty()) h.emplace("Authorization", "Bearer " + e.token);
    return h;
  }
  std::string where() const {
    return e.socket.empty() ? (e.tls ? "https://" : "") + e.host + ":" + std::to_string(e.port) : e.socket.string();
  }
  Reply reply(const httplib::Result& r) const {
    if (!r) {
      std::string why = httplib::to_string(r.error());
      if (r.error() == httplib::Error::SSLServerVerification) {
        const long v = http.get_openssl_verify_result();
        why += v != X509_V_OK ? " (goniod's certificate is not signed by a CA this client trusts: " +
                                    std::string(X509_verify_cert_error_string(v)) + "; give its CA, --ca-file)"
                              : " (goniod's certificate does not name '" + e.host + "')";
      }
      throw TransportError("no answer from goniod at " + where() + ": " + why);
    }
    Reply out{r->status, r->body, r->get_header_value("Content-Type"), {}};
    for (const auto& [k, v] : r->headers) out.headers.emplace(k, v);
    return out;
  }
};

Client::Client(Endpoint endpoint) : impl_(std::make_unique<Impl>(std::move(endpoint))) {}
Client::~Client() = default;

Reply Client::get(const std::string& path) {
  return impl_->reply(impl_->http.Get(path.c_str(), impl_->headers()));
}

Reply Client::post(const std::string& path, const std::string& body, const std::string& content_type,
                   const std::map<std::string, std::string>& headers) {
  httplib::Headers h = impl_->headers();
  for (const auto& [k, v] : headers) h.emplace(k, v);
  return impl_->reply(impl_->http.Post(path.c_str(), h, body, content_type.c_str()));
}

Reply Client::del(const std::string& path) {
  return impl_->reply(impl_->http.Delete(path.c_str(), impl_->headers()));
}

void Client::cancel() {
  impl_->cancelled = true;
  impl_->http.stop();
}

int Client::follow(const std::string& last_event_id, const std::function<bool(const SseEvent&)>& on_event) {
  httplib::Headers h = impl_->headers();
  if (!last_event_id.empty()) h.emplace("Last-Event-ID", last_event_id);
  SseParser parser;
  bool stopped = false;
  std::string refused;  // the body of a reply that is not a stream
  int status = 0;
  auto r = impl_->http.Get(
      "/v1/events", h,
      [&](const httplib::Response& res) {
        status = res.status;
        return true;
      },
      [&](const char* data, std::size_t n) {
        if (status != 200) {
          refused.append(data, n);
          return true;
        }
        if (!parser.feed({data, n}, on_event)) stopped = true;
        return !stopped && !impl_->cancelled;
      });
  if (stopped || impl_->cancelled) return 200;
  if (!r)
    throw TransportError("the event stream from goniod at " + impl_->where() +
                         " ended: " + httplib::to_string(r.error()));
  return r->status;
}

}  // namespace gonio::api
