// The OpenAPI document against the routes: every served route is documented, every documented
// route is served (asked over HTTP, it is matched: not "no_route" nor "method_not_allowed"), and
// /v1/openapi.json serves the document as the source holds it. The document's validity against
// the OpenAPI 3.1 schema is the test ApiOpenApi.ValidatesAgainstTheSchema (an npm validator).

#include <fstream>
#include <set>

#include "api_harness.h"

namespace gonio::api::test {
namespace {

using nlohmann::json;

std::set<std::pair<std::string, std::string>> documented(const json& doc) {
  std::set<std::pair<std::string, std::string>> out;
  for (const auto& [path, ops] : doc.at("paths").items())
    for (const auto& [method, op] : ops.items()) {
      std::string m = method;
      for (auto& ch : m) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
      out.insert({m, path});
    }
  return out;
}

TEST(ApiOpenApi, EveryRouteIsDocumentedAndEveryDocumentedRouteServed) {
  const json doc = json::parse(ApiServer::openapi());
  EXPECT_EQ(doc.at("openapi"), "3.1.0");
  std::set<std::pair<std::string, std::string>> served;
  for (const auto& r : ApiServer::routes()) served.insert({r.method, r.path});
  const auto docs = documented(doc);
  for (const auto& s : served) EXPECT_TRUE(docs.count(s)) << s.first << " " << s.second << " is served, not documented";
  for (const auto& d : docs) EXPECT_TRUE(served.count(d)) << d.first << " " << d.second << " is documented, not served";
  EXPECT_EQ(served.size(), 29u);
  // Each route names the role it needs, and those that need a token over TCP say so.
  for (const auto& r : ApiServer::routes()) {
    std::string m = r.method;
    for (auto& ch : m) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    const json& op = doc["paths"][r.path][m];
    EXPECT_EQ(op.contains("security"), r.mutating() || r.role == Role::admin) << r.method << " " << r.path;
    EXPECT_EQ(op.value("x-gonio-role", ""), to_string(r.role)) << r.method << " " << r.path;
  }

  // Asked over HTTP, each documented route is matched. Mutating ones without the token (401:
  // nothing moves); the event stream with a bad Last-Event-ID (400: it does not stream).
  Harness h;
  Client anonymous(h.tcp(""));
  for (const auto& [method, path] : docs) {
    std::string p = path;
    for (auto [from, to] :
         {std::pair<std::string, std::string>{"{id}", "scan-0001"}, {"{n}", "0"}, {"{file}", "report.json"}})
      if (auto at = p.find(from); at != std::string::npos) p.replace(at, from.size(), to);
    Reply r;
    if (p == "/v1/events") {
      r = anonymous.get("/v1/events?last_event_id=none");
    } else if (method == "GET") {
      r = anonymous.get(p);
    } else if (method == "POST") {
      r = anonymous.post(p);
    } else {
      r = anonymous.del(p);
    }
    const json j = r.json();
    const std::string code = j.is_object() && j.contains("error") ? j["error"].value("code", "") : "";
    EXPECT_NE(code, "no_route") << method << " " << p;
    EXPECT_NE(code, "method_not_allowed") << method << " " << p;
    EXPECT_NE(r.status, 0) << method << " " << p;
  }

  // Served as the source holds it.
  const Reply served_doc = anonymous.get("/v1/openapi.json");
  EXPECT_EQ(served_doc.status, 200);
  EXPECT_EQ(served_doc.content_type, "application/json");
  std::ifstream f(GONIO_SOURCE_DIR "/daemon/api/openapi.json");
  const std::string file((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_EQ(served_doc.body, file);
}

}  // namespace
}  // namespace gonio::api::test
