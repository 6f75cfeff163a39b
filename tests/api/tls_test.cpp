// goniod's API over TLS: a CA and certificates made here with openssl (nothing committed), a
// scan run end to end through gonioctl and the client over https, and every check that must
// refuse: an untrusted CA, another name, plain HTTP on the TLS port, key files goniod should
// not serve from.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>

#include <fstream>

#include "api_harness.h"
#include "test_pki.h"

namespace gonio::api::test {
namespace {

using nlohmann::json;

Endpoint https(const Harness& h, const fs::path& ca, const std::string& host = "127.0.0.1",
               const std::string& token = kToken) {
  Endpoint e = h.tcp(token);
  e.host = host;
  e.tls = true;
  e.ca_file = ca;
  return e;
}

TEST(ApiTls, AScanRunsOverHttpsEndToEnd) {
  REQUIRE_GL();
  Pki pki;
  ASSERT_TRUE(pki.made) << "openssl could not make the test certificates";
  Harness h(Harness::small_config(), 4096, {}, {pki.cert, pki.key});
  const std::string port = std::to_string(h.server->port());
  const fs::path token = h.dir.path / "token";
  std::ofstream(token) << kToken << "\n";

  // gonioctl: status, then a scan created, started and followed to its end, all over https.
  const std::string ctl = "--port " + port + " --ca-file " + pki.ca.string() + " --token-file " + token.string();
  Outcome r = gonioctl(ctl + " status");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(Contains(r.out, "goniod v1")) << r.out;
  const fs::path spec = h.dir.path / "scan.toml";
  std::ofstream(spec) << planned_spec(3);
  r = gonioctl(ctl + " --json scan create " + spec.string());
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string id = json::parse(r.out)["id"];
  Follower events(https(h, pki.ca));  // the event stream over TLS too
  r = gonioctl(ctl + " scan start " + id + " --follow");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(Contains(r.out, id + " completed")) << r.out;
  ASSERT_TRUE(events.wait([&](const auto& evs) { return has_state(evs, id, "completed"); }));
  int views = 0;
  for (const auto& e : events.copy()) views += e.type == "view";
  EXPECT_EQ(views, 3);

  // The client: the views and a frame.
  Client c(https(h, pki.ca));
  const Reply listed = c.get("/v1/scans/" + id + "/views");
  ASSERT_EQ(listed.status, 200) << listed.body;
  EXPECT_EQ(listed.json()["views"].size(), 3u);
  const Reply frame = c.get("/v1/scans/" + id + "/views/2/frame.png");
  EXPECT_EQ(frame.status, 200);
  EXPECT_EQ(frame.content_type, "image/png");
  EXPECT_GT(frame.body.size(), 1000u);
  EXPECT_EQ(h.server->load(true).failed_handshakes, 0);
}

// Whatever arrives on `port` after a plain HTTP request, until the server closes or 5 s pass.
std::string plain_request(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string got;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) {
    const std::string req = "GET /v1/status HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
    [[maybe_unused]] const ssize_t sent = ::send(fd, req.data(), req.size(), MSG_NOSIGNAL);
    char buf[4096];
    pollfd p{fd, POLLIN, 0};
    while (::poll(&p, 1, 5000) > 0) {
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n <= 0) break;
      got.append(buf, static_cast<std::size_t>(n));
    }
  }
  ::close(fd);
  return got;
}

TEST(ApiTls, CertificatesAreCheckedWhereTheyMustBe) {
  Pki pki;
  ASSERT_TRUE(pki.made) << "openssl could not make the test certificates";
  Harness h(Harness::small_config(), 4096, {}, {pki.cert, pki.key});
  EXPECT_EQ(Client(https(h, pki.ca)).get("/v1/status").status, 200);

  auto refusal = [](const Endpoint& e) {
    try {
      const Reply r = Client(e).get("/v1/status");
      return "answered " + std::to_string(r.status);
    } catch (const TransportError& err) {
      return std::string(err.what());
    }
  };
  // A CA the client does not trust, the system's (which never signed this one), another name.
  EXPECT_TRUE(Contains(refusal(https(h, pki.other_ca)), "is not signed by a CA this client trusts"))
      << refusal(https(h, pki.other_ca));
  EXPECT_TRUE(Contains(refusal(https(h, "")), "is not signed by a CA this client trusts")) << refusal(https(h, ""));
  EXPECT_TRUE(Contains(refusal(https(h, pki.ca, "localhost")), "goniod's certificate does not name 'localhost'"))
      << refusal(https(h, pki.ca, "localhost"));
  // gonioctl says so, exiting 3 (unreachable).
  const Outcome r =
      gonioctl("--port " + std::to_string(h.server->port()) + " --ca-file " + pki.other_ca.string() + " status");
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_TRUE(Contains(r.out, "unable to get local issuer certificate; give its CA, --ca-file")) << r.out;

  // Plain HTTP to the TLS port gets nothing HTTP: no status line, no goniod; the server counts
  // a failed handshake.
  const long failed = h.server->load(true).failed_handshakes;
  const std::string plain = plain_request(h.server->port());
  EXPECT_FALSE(Contains(plain, "HTTP/1.1")) << plain;
  EXPECT_FALSE(Contains(plain, "goniod")) << plain;
  EXPECT_TRUE(poll_until([&] { return h.server->load(true).failed_handshakes == failed + 1; }))
      << h.server->load(true).failed_handshakes << " after " << failed;
  EXPECT_TRUE(Contains(refusal(h.tcp()), "no answer from goniod")) << refusal(h.tcp());
  // A token is not sent in plain text off loopback (TEST-NET-1: nothing is reached).
  Endpoint far = h.tcp();
  far.host = "192.0.2.1";
  EXPECT_TRUE(Contains(refusal(far), "the token would cross the network to 192.0.2.1 in plain text")) << refusal(far);
  EXPECT_EQ(Client(https(h, pki.ca)).get("/v1/status").status, 200) << "the refusals left it serving";
}

TEST(ApiTls, KeyFilesGoniodShouldNotServeFromAreRefusedNamingTheFile) {
  Pki pki;
  ASSERT_TRUE(pki.made) << "openssl could not make the test certificates";
  auto refusal = [&](const fs::path& cert, const fs::path& key) {
    try {
      Harness h(Harness::small_config(), 4096, {}, {cert, key});
      return std::string("served");
    } catch (const ApiError& e) {
      return std::string(e.what());
    }
  };
  const fs::path missing = pki.dir.path / "none.pem";
  EXPECT_TRUE(Contains(refusal(missing, pki.key), "[api] tls_cert '" + missing.string() + "': No such file"))
      << refusal(missing, pki.key);
  EXPECT_TRUE(Contains(
      refusal(pki.cert, pki.stray_key),
      "[api] tls_key '" + pki.stray_key.string() + "' is not the key of the certificate '" + pki.cert.string() + "'"))
      << refusal(pki.cert, pki.stray_key);
  EXPECT_TRUE(Contains(refusal(pki.key, pki.key), "[api] tls_cert '" + pki.key.string() + "' is not a PEM certificate"))
      << refusal(pki.key, pki.key);
  const fs::path cert_as_key = pki.dir.path / "cert-as-key.pem";
  fs::copy_file(pki.cert, cert_as_key);
  fs::permissions(cert_as_key, fs::perms::owner_read | fs::perms::owner_write);
  EXPECT_TRUE(Contains(refusal(pki.cert, cert_as_key),
                       "[api] tls_key '" + cert_as_key.string() + "' is not a PEM private key goniod can read"))
      << refusal(pki.cert, cert_as_key);
  fs::permissions(pki.key, fs::perms::others_read, fs::perm_options::add);
  EXPECT_TRUE(Contains(refusal(pki.cert, pki.key), "[api] tls_key '" + pki.key.string() + "' may be read by others"))
      << refusal(pki.cert, pki.key);
  fs::permissions(pki.key, fs::perms::others_read, fs::perm_options::remove);
  fs::permissions(pki.key, fs::perms::group_read, fs::perm_options::add);  // 0640: goniod's group may read it
  EXPECT_EQ(refusal(pki.cert, pki.key), "served");
  EXPECT_TRUE(Contains(refusal(pki.cert, ""), "tls_cert and tls_key go together")) << refusal(pki.cert, "");
}

}  // namespace
}  // namespace gonio::api::test
