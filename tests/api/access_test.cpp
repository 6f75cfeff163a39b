// Roles and the audit trail, over real HTTP: every route of the API asked by every role (and by
// no token, a wrong one, and the socket), each allowed or refused as its role says; every POST
// and DELETE leaving exactly one audit entry with its outcome; the trail read a page at a time.

#include <fstream>
#include <map>
#include <set>

#include "api_harness.h"

namespace gonio::api::test {
namespace {

using nlohmann::json;

// A route's path with its parameters filled in: a scan that does not exist, so nothing the call
// is allowed to do finds anything to do it to.
std::string concrete(const std::string& path) {
  std::string p = path;
  for (auto [from, to] :
       {std::pair<std::string, std::string>{"{id}", "scan-9999"}, {"{n}", "0"}, {"{file}", "report.json"}})
    if (auto at = p.find(from); at != std::string::npos) p.replace(at, from.size(), to);
  return p;
}

// One call of a route. A POST or DELETE brings a body no route takes ({"unexpected": 1}), so
// that an allowed call is refused by its own input checks (400, 404) and nothing moves; the
// e-stop acts whatever its body holds.
Reply ask(Client& c, const ApiServer::Route& r) {
  const std::string p = concrete(r.path);
  if (p == "/v1/events") return c.get("/v1/events?last_event_id=none");  // 400: it does not stream
  if (r.method == "GET") return c.get(p);
  if (r.method == "POST") return c.post(p, R"({"unexpected": 1})");
  return c.del(p);
}

std::string error_code(const Reply& r) {
  const json j = r.json();
  return j.is_object() && j.contains("error") ? j["error"].value("code", "") : "";
}

TEST(ApiRoles, EveryRouteIsAllowedOrRefusedAsItsRoleSays) {
  Harness h;
  struct Caller {
    std::string name;
    std::optional<Role> role;
    Endpoint endpoint;
  };
  std::vector<Caller> callers = {{"no token", std::nullopt, h.tcp("")},
                                 {"observer", Role::observer, h.tcp(kObserverToken)},
                                 {"operator", Role::operator_, h.tcp(kToken)},
                                 {"admin", Role::admin, h.tcp(kAdminToken)}};
  int allowed = 0, refused = 0;
  for (const auto& caller : callers) {
    Client c(caller.endpoint);
    for (const auto& r : ApiServer::routes()) {
      const Reply reply = ask(c, r);
      const std::string what = caller.name + ": " + r.method + " " + r.path + " -> " + std::to_string(reply.status) +
                               " " + reply.body.substr(0, 300);
      const bool open_read = !r.mutating() && r.role < Role::admin;
      const bool may = open_read || (caller.role && *caller.role >= r.role);
      if (may) {
        ++allowed;
        EXPECT_NE(reply.status, 401) << what;
        EXPECT_NE(reply.status, 403) << what;
        EXPECT_NE(reply.status, 0) << what;
      } else if (!caller.role) {
        ++refused;
        EXPECT_EQ(reply.status, 401) << what;
        EXPECT_EQ(error_code(reply), "unauthorized") << what;
        EXPECT_TRUE(Contains(reply.body, std::string("with the role ") + to_string(r.role))) << what;
      } else {
        ++refused;
        EXPECT_EQ(reply.status, 403) << what;
        EXPECT_EQ(error_code(reply), "forbidden") << what;
        EXPECT_TRUE(Contains(
            reply.body, r.method + " " + r.path + " needs the role " + to_string(r.role) + " or higher; the token '"))
            << what;
      }
      if (r.path == "/v1/rig/estop") {  // it acted: the rig is cleared for the next caller
        if (may) {
          EXPECT_EQ(reply.status, 200) << what;
        }
        ASSERT_EQ(Client(h.unix_socket()).post("/v1/rig/clear").status, 200);
      }
    }
  }
  // 29 routes: 16 open to an observer (15 GETs and the e-stop), the rig and scans (11) an
  // operator's, deleting and the audit (2) an admin's.
  EXPECT_EQ(allowed + refused, 4 * 29);
  EXPECT_EQ(refused, 14 /* no token */ + 13 /* observer */ + 2 /* operator */);

  // A wrong token is refused everywhere, GETs too; the socket may do everything.
  Client wrong(h.tcp("not-a-token-of-this-goniod-0123456789abcdef"));
  Client socket(h.unix_socket());
  for (const auto& r : ApiServer::routes()) {
    const Reply w = ask(wrong, r);
    EXPECT_EQ(w.status, 401) << r.method << " " << r.path << ": " << w.body;
    EXPECT_TRUE(Contains(w.body, "the bearer token is wrong")) << w.body;
    const Reply s = ask(socket, r);
    EXPECT_NE(s.status, 401) << r.method << " " << r.path << ": " << s.body;
    EXPECT_NE(s.status, 403) << r.method << " " << r.path << ": " << s.body;
    if (r.path == "/v1/rig/estop") {
      ASSERT_EQ(socket.post("/v1/rig/clear").status, 200);
    }
  }
}

TEST(ApiRoles, AnObserverEStopsTheRigAndAnOperatorClearsIt) {
  Harness h;
  Client observer(h.tcp(kObserverToken)), op(h.tcp(kToken));
  EXPECT_EQ(observer.post("/v1/rig/estop").status, 200);
  EXPECT_ERROR(observer.post("/v1/rig/clear"), 403, "forbidden", "needs the role operator or higher");
  EXPECT_ERROR(op.post("/v1/rig/home"), 422, "axis_fault", "");  // still e-stopped
  EXPECT_EQ(op.post("/v1/rig/clear").status, 200);
}

TEST(ApiTokens, TheTokensFileIsCheckedNamingTheLineAndKey) {
  TempDir d;
  auto write = [&](const std::string& name, const std::string& text, fs::perms mode) {
    const fs::path p = d.path / name;
    std::ofstream(p) << text;
    fs::permissions(p, mode);
    return p;
  };
  const auto owner = fs::perms::owner_read | fs::perms::owner_write;
  const std::string secret = "s-0123456789abcdef0123456789abcdef";
  const fs::path good =
      write("good.toml",
            "[[token]]\nname = \"ada\"\nrole = \"admin\"\nsecret = \"" + secret +
                "a\"\n[[token]]\nname = \"olive\"\nrole = \"observer\"\nsecret = \"" + secret + "o\"\n",
            owner);
  const auto tokens = load_tokens(good);
  ASSERT_EQ(tokens.size(), 2u);
  EXPECT_EQ(tokens[0].name, "ada");
  EXPECT_EQ(tokens[0].role, Role::admin);
  EXPECT_EQ(tokens[1].role, Role::observer);
  const std::string olive = secret + "o";
  ASSERT_NE(find_token(tokens, olive), nullptr);
  EXPECT_EQ(find_token(tokens, olive)->name, "olive");
  EXPECT_EQ(find_token(tokens, olive.substr(0, 20)), nullptr);
  EXPECT_EQ(find_token(tokens, ""), nullptr);

  auto refused = [&](const fs::path& p) {
    try {
      load_tokens(p);
      return std::string("accepted");
    } catch (const ApiError& e) {
      return std::string(e.what());
    }
  };
  std::ofstream(d.path / "readable.toml") << "[[token]]\n";
  fs::permissions(d.path / "readable.toml", owner | fs::perms::group_read);
  // Readable by a group that is not goniod's own: refused (its own group may read it).
  ASSERT_EQ(::chown((d.path / "readable.toml").c_str(), static_cast<uid_t>(-1), ::getegid() + 1), 0)
      << "cannot change the test file's group (the test needs to own it)";
  EXPECT_TRUE(Contains(refused(d.path / "readable.toml"), "may be read by others: chmod 600 it"))
      << refused(d.path / "readable.toml");
  fs::permissions(d.path / "readable.toml", owner | fs::perms::others_read);
  EXPECT_TRUE(Contains(refused(d.path / "readable.toml"), "may be read by others"))
      << refused(d.path / "readable.toml");
  EXPECT_TRUE(Contains(refused(d.path / "missing.toml"), "cannot read the API tokens file"));
  const std::map<std::string, std::string> bad = {
      {"[[token]]\nname = \"a\"\nrole = \"root\"\nsecret = \"" + secret + "\"\n",
       ":3: token[0].role: 'root' is not observer, operator or admin"},
      {"[[token]]\nname = \"a\"\nrole = \"admin\"\nsecret = \"short\"\n",
       ":4: token[0].secret: must be at least 32 characters"},
      {"[[token]]\nname = \"a\"\nrole = \"admin\"\n", "token[0].secret: missing"},
      {"[[token]]\nname = \"a\"\nrole = \"admin\"\nsecret = \"" + secret +
           "\"\n[[token]]\nname = \"a\"\nrole = " + "\"observer\"\nsecret = \"" + secret + "x\"\n",
       ":6: token[1].name: 'a' is given twice"},
      {"[[token]]\nname = \"a\"\nrole = \"admin\"\nsecret = \"" + secret +
           "\"\n[[token]]\nname = \"b\"\nrole = " + "\"observer\"\nsecret = \"" + secret + "\"\n",
       ":8: token[1].secret: is also another token's"},
      {"[[token]]\nname = \"a\"\nrole = \"admin\"\nsecret = \"" + secret + "\"\nexpires = 3\n",
       ":5: token[0].expires: unknown key"},
      {"token = \"" + secret + "\"\n", ":1: token: must be one [[token]] table per token"},
  };
  int n = 0;
  for (const auto& [text, why] : bad) {
    const std::string message = refused(write("bad" + std::to_string(n++) + ".toml", text, owner));
    EXPECT_TRUE(Contains(message, why)) << message << "\n  wanted: " << why;
  }
}

// The audit's entries, every page followed, oldest first.
std::vector<json> whole_audit(Client& admin, const std::string& query = "") {
  std::vector<json> all;
  std::string next = "/v1/audit?limit=7" + query;
  for (int pages = 0; !next.empty() && pages < 1000; ++pages) {
    const Reply r = admin.get(next);
    EXPECT_EQ(r.status, 200) << r.body;
    const json j = r.json();
    for (const auto& e : j["entries"]) all.push_back(e);
    next = j["next"].is_string() ? j["next"].get<std::string>() : "";
  }
  std::reverse(all.begin(), all.end());
  return all;
}

TEST(ApiAudit, EveryCallThatWouldChangeSomethingLeavesOneEntryWithItsOutcome) {
  Harness h;
  Client admin(h.tcp(kAdminToken)), op(h.tcp(kToken)), anonymous(h.tcp("")), socket(h.unix_socket());
  Client wrong(h.tcp("not-a-token-of-this-goniod-0123456789abcdef"));
  struct Made {
    std::string who, method, route;
    int status;
  };
  std::vector<Made> made;
  auto record = [&](Client& c, const std::string& who, const ApiServer::Route& r) {
    const Reply reply = ask(c, r);
    made.push_back({who, r.method, r.path, reply.status});
    if (r.path == "/v1/rig/estop") {
      EXPECT_EQ(socket.post("/v1/rig/clear").status, 200);
    }
  };
  int mutating = 0;
  for (const auto& r : ApiServer::routes()) {
    if (!r.mutating()) {
      ask(admin, r);  // a GET leaves nothing
      continue;
    }
    ++mutating;
    record(admin, "ada", r);
    // Without a valid token: refused (401) before anything is written, so nobody without one
    // can fill the trail.
    EXPECT_EQ(ask(anonymous, r).status, 401);
    EXPECT_EQ(ask(wrong, r).status, 401);
  }
  EXPECT_EQ(mutating, 13);
  // A token's holder is on record, refused or not.
  record(op, "oscar",
         *std::find_if(ApiServer::routes().begin(), ApiServer::routes().end(),
                       [](const ApiServer::Route& r) { return r.method == "DELETE"; }));
  EXPECT_EQ(made.back().status, 403);
  // Calls that act, with what they asked.
  const Reply created = op.post("/v1/scans", planned_spec(2), "application/toml");
  ASSERT_EQ(created.status, 201) << created.body;
  made.push_back({"oscar", "POST", "/v1/scans", 201});
  const std::string id = created.json()["id"];
  const Reply validated = op.post("/v1/scans/" + id + "/validate");
  made.push_back({"oscar", "POST", "/v1/scans/{id}/validate", validated.status});
  const Reply removed = socket.del("/v1/scans/" + id);
  ASSERT_EQ(removed.status, 200) << removed.body;
  made.push_back({"socket (uid " + std::to_string(::getuid()) + ")", "DELETE", "/v1/scans/{id}", 200});
  const std::size_t clears =
      std::count_if(made.begin(), made.end(), [](const Made& m) { return m.route == "/v1/rig/estop"; });
  // The e-stop's entry is written by the audit's own thread, after its reply.
  ASSERT_TRUE(
      poll_until([&] { return whole_audit(admin).size() == made.size() + clears; }, std::chrono::milliseconds(10)));

  // Exactly one entry for each call (the socket's clears after each e-stop too), in order.
  std::vector<json> entries = whole_audit(admin);
  std::erase_if(entries, [&](const json& e) { return e["route"] == "/v1/rig/clear" && e["who"] != "ada"; });
  // In the order the calls came (the e-stop's entry is written after the calls that follow it).
  std::stable_sort(entries.begin(), entries.end(),
                   [](const json& a, const json& b) { return a["time"].get<double>() < b["time"].get<double>(); });
  ASSERT_EQ(entries.size(), made.size()) << json(entries).dump(1);
  EXPECT_EQ(whole_audit(admin).size(), made.size() + clears);
  for (std::size_t i = 0; i < made.size(); ++i) {
    const json& e = entries[i];
    const std::string what = e.dump();
    EXPECT_EQ(e["who"], made[i].who) << what;
    EXPECT_EQ(e["method"], made[i].method) << what;
    EXPECT_EQ(e["route"], made[i].route) << what;
    EXPECT_EQ(e["status"], made[i].status) << what;
    EXPECT_EQ(e["address"], made[i].who.rfind("socket", 0) == 0 ? "" : "127.0.0.1") << what;
    EXPECT_TRUE(e["outcome"].is_string()) << what;
    EXPECT_EQ(e["outcome"] == "ok", made[i].status < 400) << what;
    EXPECT_GE(e["finished"].get<double>(), e["time"].get<double>()) << what;
    if (made[i].status == 403) {
      EXPECT_TRUE(Contains(e["outcome"].get<std::string>(), "forbidden: DELETE /v1/scans/{id} needs the role admin"))
          << what;
    }
    EXPECT_FALSE(Contains(what, kAdminToken) || Contains(what, kToken)) << "a token in the audit: " << what;
  }
  const json& create = entries[entries.size() - 3];
  EXPECT_EQ(create["role"], "operator");
  EXPECT_TRUE(Contains(create["params"]["body"].get<std::string>(), "strategy = \"planner\"")) << create.dump();
  EXPECT_EQ(entries[entries.size() - 2]["params"]["id"], id);
  EXPECT_EQ(entries.back()["role"], "admin");
  const json jog = *std::find_if(entries.begin(), entries.end(),
                                 [](const json& e) { return e["route"] == "/v1/rig/jog" && e["who"] == "ada"; });
  EXPECT_EQ(jog["params"]["body"], json({{"unexpected", 1}}));
  EXPECT_EQ(jog["status"], 400);
  EXPECT_TRUE(Contains(jog["outcome"].get<std::string>(), "bad_request: axis: missing")) << jog.dump();

  // Filtered by route and by time, paged the same.
  const auto starts = whole_audit(admin, "&route=%2Fv1%2Fscans%2F%7Bid%7D%2Fstart");
  EXPECT_EQ(starts.size(), 1u);  // ada's (the anonymous one left none)
  for (const auto& e : starts) EXPECT_EQ(e["route"], "/v1/scans/{id}/start");
  // Between the refused delete's time and the scan's creation.
  char split[32];
  std::snprintf(
      split, sizeof split, "%.6f",
      0.5 * (entries[entries.size() - 4]["time"].get<double>() + entries[entries.size() - 3]["time"].get<double>()));
  EXPECT_EQ(whole_audit(admin, std::string("&since=") + split).size(), 3u);
  EXPECT_EQ(whole_audit(admin, std::string("&until=") + split).size(), whole_audit(admin).size() - 3);
  EXPECT_ERROR(admin.get("/v1/audit?route=/v1/status"), 400, "bad_request", "is no audited route");
  EXPECT_ERROR(admin.get("/v1/audit?limit=0"), 400, "bad_request", "limit: '0' is not a number in its range");
  EXPECT_ERROR(admin.get("/v1/audit?who=ada"), 400, "bad_request", "who: unknown parameter");
  EXPECT_ERROR(op.get("/v1/audit"), 403, "forbidden", "GET /v1/audit needs the role admin or higher");
  EXPECT_ERROR(anonymous.get("/v1/audit"), 401, "unauthorized", "with the role admin");
}

TEST(ApiAudit, EntriesPastTheirDaysAreRemovedAtStart) {
  TempDir d;
  const fs::path state = d.path / "state";
  {
    gdm::Journal j(state);
    gdm::AuditEntry old_one, recent;
    old_one.time = 1000.0;  // 1970
    old_one.method = recent.method = "POST";
    old_one.route = recent.route = "/v1/rig/home";
    j.audit_end(j.audit_begin(old_one), 200, "ok");
    j.audit_end(j.audit_begin(recent), 200, "ok");
  }
  gdm::ApiConfig config = Harness::small_config();
  config.audit_days = 30;
  Harness h(config, 4096, state);
  const auto left = h.engine->journal().audit({});
  ASSERT_EQ(left.size(), 1u);
  EXPECT_GT(left[0].time, 1e9);
}

TEST(ApiIdempotency, AKeyHoldsItsReplyForItsWindowAndIsFreedByAFailure) {
  TempDir d;
  gdm::Journal j(d.path / "state");
  EXPECT_FALSE(j.idempotency_claim("k1", "digest-a", 3600)) << "a new key is claimed";
  auto pending = j.idempotency_claim("k1", "digest-a", 3600);
  ASSERT_TRUE(pending);
  EXPECT_FALSE(pending->status) << "its first call has not ended";
  j.idempotency_finish("k1", 201, R"({"id":"scan-0001"})", "/v1/scans/scan-0001");
  const auto done = j.idempotency_claim("k1", "digest-b", 3600);
  ASSERT_TRUE(done);
  EXPECT_EQ(done->request, "digest-a");  // the caller compares: another request is refused
  EXPECT_EQ(done->status, 201);
  EXPECT_EQ(done->location, "/v1/scans/scan-0001");
  {
    gdm::Journal again(d.path / "state");  // goniod started again: the key holds
    EXPECT_EQ(again.idempotency_claim("k1", "digest-a", 3600)->body, R"({"id":"scan-0001"})");
  }
  EXPECT_FALSE(j.idempotency_claim("k1", "digest-a", 0)) << "past its window the key is free";
  j.idempotency_release("k1");
  EXPECT_FALSE(j.idempotency_claim("k1", "digest-c", 3600)) << "released, the key is free";
}

TEST(ApiIdempotency, AKeyOnARouteThatTakesNoneOrMalformedIsRefused) {
  Harness h;
  Client c(h.tcp());
  auto with_key = [&](const std::string& path, const std::string& key) {
    return c.post(path, "", "application/json", {{"Idempotency-Key", key}});
  };
  EXPECT_ERROR(with_key("/v1/rig/home", "k"), 400, "bad_request", "Idempotency-Key: POST /v1/rig/home takes none");
  EXPECT_ERROR(with_key("/v1/scans/scan-9999/start", std::string(256, 'k')), 400, "bad_request",
               "must be 1 to 255 visible ASCII characters");
  EXPECT_ERROR(with_key("/v1/scans/scan-9999/start", "two words"), 400, "bad_request", "visible ASCII");
  // A refusal is a reply too: the same call again gets it, replayed.
  const Reply first = with_key("/v1/scans/scan-9999/start", "start-1");
  EXPECT_EQ(first.status, 404);
  const Reply again = with_key("/v1/scans/scan-9999/start", "start-1");
  EXPECT_EQ(again.status, 404);
  EXPECT_EQ(again.body, first.body);
  EXPECT_EQ(again.headers.count("Idempotent-Replayed"), 1u);
}

}  // namespace
}  // namespace gonio::api::test
