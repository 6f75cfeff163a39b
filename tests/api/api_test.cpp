// goniod's API end to end over real HTTP (loopback TCP and the Unix socket) against a real
// engine on the simulated rig: a scan's whole life, the event stream and its replay, auth, and
// bad input, each refusal checked for its status, code and message.

#include <sys/stat.h>

#include <algorithm>
#include <fstream>
#include <numbers>
#include <set>

#include "../small_disk.h"
#include "api_harness.h"
#include "gonio/device/rig_config.h"

namespace gonio::api::test {
namespace {

using nlohmann::json;
constexpr double kDeg = std::numbers::pi / 180.0;

// A scan's life through the API, as lab software drives it: create, validate, start, follow the
// events, pause at view 2, resume, abort at view 4, fetch its views and a frame.
void RunScanLife(Harness& h, const Endpoint& e) {
  Client c(e);
  Follower events(e);
  ASSERT_TRUE(events.wait([](const auto& evs) { return !evs.empty(); }));
  EXPECT_EQ(events.copy().front().type, "snapshot");

  Reply r = c.post("/v1/scans", planned_spec(10), "application/toml");
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string id = r.json()["id"];
  EXPECT_EQ(r.json()["state"], "created");
  EXPECT_EQ(r.json()["views_total"], 10);

  r = c.post("/v1/scans/" + id + "/validate");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_TRUE(r.json()["ok"].get<bool>());
  EXPECT_GT(r.json()["predicted_s"].get<double>(), 0.0);
  EXPECT_EQ(r.json()["scan"]["state"], "validated");

  h.gate.arm(1);  // held once view index 1 (the second) is committed
  r = c.post("/v1/scans/" + id + "/start");
  ASSERT_EQ(r.status, 200) << r.body;
  ASSERT_TRUE(h.gate.wait_held());
  r = c.post("/v1/scans/" + id + "/pause");
  EXPECT_EQ(r.status, 200) << r.body;
  h.gate.release();
  ASSERT_TRUE(events.wait([&](const auto& evs) { return has_state(evs, id, "paused"); }));
  // The views in the pipeline when the pause came are committed: one to three after view 1.
  r = c.get("/v1/scans/" + id);
  EXPECT_EQ(r.json()["state"], "paused");
  const int paused_after = r.json()["views_done"];
  EXPECT_GE(paused_after, 2);
  EXPECT_LE(paused_after, 4);

  // A second start is refused in words: it is paused.
  EXPECT_ERROR(c.post("/v1/scans/" + id + "/start"), 409, "conflict", "is paused: only a validated scan starts");

  h.gate.arm(paused_after);  // the first view of the resumed run
  r = c.post("/v1/scans/" + id + "/resume");
  ASSERT_EQ(r.status, 200) << r.body;
  ASSERT_TRUE(h.gate.wait_held());
  // The rig is the scan's while it runs.
  EXPECT_ERROR(c.post("/v1/rig/home"), 409, "conflict", "a scan is running");
  const json st = c.get("/v1/status").json();
  EXPECT_EQ(st["active"]["id"], id);
  EXPECT_FALSE(st["rig"]["available"].get<bool>());
  EXPECT_ERROR(Client(h.tcp(kAdminToken)).del("/v1/scans/" + id), 409, "conflict", "pause or abort it first");
  r = c.post("/v1/scans/" + id + "/abort");
  EXPECT_EQ(r.status, 200) << r.body;
  h.gate.release();
  ASSERT_TRUE(events.wait([&](const auto& evs) { return has_state(evs, id, "aborted"); }));

  r = c.get("/v1/scans/" + id);
  EXPECT_EQ(r.json()["state"], "aborted");
  const int done = r.json()["views_done"];
  EXPECT_GE(done, paused_after + 1);
  EXPECT_LE(done, paused_after + 3);
  EXPECT_EQ(r.json()["message"], "aborted after " + std::to_string(done) + " views");
  r = c.get("/v1/scans/" + id + "/views");
  ASSERT_EQ(r.status, 200);
  const json views = r.json()["views"];
  ASSERT_EQ(static_cast<int>(views.size()), done);
  for (int k = 0; k < done; ++k) EXPECT_EQ(views[k]["index"], k);

  // The events: states in order, and a view event per committed view with its metrics and ETA.
  const auto evs = events.copy();
  std::vector<std::string> states;
  std::vector<int> indices;
  std::set<std::uint64_t> ids;
  for (const auto& ev : evs) {
    EXPECT_FALSE(ev.id.empty());
    ids.insert(std::stoull(ev.id));
    if (ev.type == "scan" && data(ev)["id"] == id) states.push_back(data(ev)["state"]);
    if (ev.type == "view") {
      const json d = data(ev);
      indices.push_back(d["index"]);
      EXPECT_EQ(d["total"], 10);
      EXPECT_EQ(d["metrics"]["rank_fraction"].size(), 5u);
      EXPECT_GE(d["eta_s"].get<double>(), 0.0);
    }
  }
  EXPECT_EQ(ids.size(), evs.size()) << "event ids repeat";
  EXPECT_EQ(states,
            (std::vector<std::string>{"validated", "queued", "running", "paused", "queued", "running", "aborted"}));
  ASSERT_EQ(static_cast<int>(indices.size()), done);
  for (int k = 0; k < done; ++k) EXPECT_EQ(indices[k], k);

  // A frame: the PNG the journal wrote, byte for byte; the radiance as OpenEXR.
  r = c.get("/v1/scans/" + id + "/views/1/frame.png");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(r.content_type, "image/png");
  std::ifstream f(h.engine->journal().view_dir(id, 1) / "lit_2.png", std::ios::binary);
  const std::string file((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_EQ(r.body.size(), file.size());
  EXPECT_TRUE(r.body == file);
  EXPECT_EQ(r.body.substr(1, 3), "PNG");
  r = c.get("/v1/scans/" + id + "/views/0/frame.exr");
  ASSERT_EQ(r.status, 200);
  EXPECT_EQ(r.body.substr(0, 4), std::string("\x76\x2f\x31\x01", 4));
  EXPECT_ERROR(c.get("/v1/scans/" + id + "/views/" + std::to_string(done) + "/frame.png"), 404, "no_view",
               "has no committed view " + std::to_string(done));
  EXPECT_ERROR(c.get("/v1/scans/" + id + "/views/x1/frame.png"), 404, "no_view", "'x1' is not a view index");

  // The fit goniod made after each view: its maps and results.
  r = c.get("/v1/scans/" + id + "/maps/uncertainty.png");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(r.content_type, "image/png");
  EXPECT_EQ(r.body.substr(1, 3), "PNG");
  r = c.get("/v1/scans/" + id + "/maps/rank.png");
  ASSERT_EQ(r.status, 200) << r.body;
  r = c.get("/v1/scans/" + id + "/fit/report.json");
  ASSERT_EQ(r.status, 200) << r.body;
  const json report = json::parse(r.body);
  EXPECT_EQ(report["views"].size(), static_cast<std::size_t>(done));
  EXPECT_EQ(report["atlas"], kFitAtlas);
  r = c.get("/v1/scans/" + id + "/fit/object.obj");
  ASSERT_EQ(r.status, 200);
  EXPECT_NE(r.body.find("mtllib object.mtl"), std::string::npos);
  EXPECT_ERROR(c.get("/v1/scans/" + id + "/fit/samples.bin"), 404, "no_file", "no fitted result 'samples.bin'");
  EXPECT_ERROR(c.get("/v1/scans/" + id + "/fit/.."), 404, "no_file", "no fitted result '..'");

  if (e.socket.empty())  // over TCP an operator may not delete; over the socket anyone may
    EXPECT_ERROR(c.del("/v1/scans/" + id), 403, "forbidden", "DELETE /v1/scans/{id} needs the role admin or higher");
  r = Client(h.tcp(kAdminToken)).del("/v1/scans/" + id);
  EXPECT_EQ(r.status, 200) << r.body;
  EXPECT_ERROR(c.get("/v1/scans/" + id), 404, "no_scan", "there is no scan '" + id + "'");
}

TEST(Api, ScanLifeOverTcp) {
  REQUIRE_GL();
  Harness h;
  RunScanLife(h, h.tcp());
}

TEST(Api, ScanLifeOverTheUnixSocket) {
  REQUIRE_GL();
  Harness h;
  struct stat st {};
  ASSERT_EQ(::stat(h.server->socket().c_str(), &st), 0);
  EXPECT_TRUE(S_ISSOCK(st.st_mode));
  EXPECT_EQ(st.st_mode & 0777, 0660u);
  RunScanLife(h, h.unix_socket());  // no token: the socket's mode guards it
}

// The rig by hand: home, jog, move, capture, e-stop and clear, with the events they cause; a jog
// past a soft limit is refused before anything reaches the wire.
TEST(Api, ManualRigControl) {
  REQUIRE_GL();
  Harness h;
  Client c(h.tcp());
  Follower events(h.tcp());
  Reply r = c.post("/v1/rig/home");
  ASSERT_EQ(r.status, 200) << r.body;
  const auto homed = h.sim.server().joints();
  r = c.post("/v1/rig/jog", R"({"axis": "turntable", "degrees": 10})");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_NEAR(h.sim.server().joints().turntable - homed.turntable, 10 * kDeg, 1e-3);
  const std::size_t sent = h.sim.server().received_targets().size();
  EXPECT_ERROR(c.post("/v1/rig/jog", R"({"axis": "camera_arm", "degrees": 200})"), 422, "axis_fault",
               "beyond the soft limits");
  EXPECT_EQ(h.sim.server().received_targets().size(), sent);
  EXPECT_ERROR(c.post("/v1/rig/jog", R"({"axis": "elbow", "degrees": 1})"), 409, "conflict",
               "the rig has no axis 'elbow'");
  r = c.post("/v1/rig/move", R"({"camera": [1, 0, 1], "light": [0, 1, 1]})");
  EXPECT_EQ(r.status, 200) << r.body;
  r = c.post("/v1/rig/capture", R"({"hdr_frames": 3, "dark_frames": false})");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(r.json()["width"], 320);
  EXPECT_EQ(r.json()["exposures_s"].size(), 3u);
  EXPECT_FALSE(r.json()["dark_frames"].get<bool>());
  const json st = c.get("/v1/status").json();
  EXPECT_TRUE(st["rig"]["available"].get<bool>());
  EXPECT_EQ(st["rig"]["axes"].size(), 4u);
  EXPECT_TRUE(Contains(st["rig"]["axes"][0].get<std::string>(), "turntable ready"));

  EXPECT_EQ(c.post("/v1/rig/estop").status, 200);
  EXPECT_ERROR(c.post("/v1/rig/jog", R"({"axis": "turntable", "degrees": 1})"), 422, "axis_fault", "e-stopped");
  EXPECT_EQ(c.post("/v1/rig/clear").status, 200);
  EXPECT_EQ(c.post("/v1/rig/home").status, 200);
  ASSERT_TRUE(events.wait([](const auto& evs) {
    int rig = 0;
    bool estop = false, fault = false;
    for (const auto& e : evs) {
      rig += e.type == "rig";
      estop = estop || e.type == "estop";
      fault = fault || (e.type == "fault" && Contains(e.data, "e-stopped"));
    }
    return rig == 6 && estop && fault;  // home, jog, move, capture, clear, home
  }));
}

// A client that drops out and reconnects with Last-Event-ID gets exactly the events it missed:
// its events and an uninterrupted client's are the same list.
TEST(Api, LastEventIdReplayLosesNothing) {
  REQUIRE_GL();
  Harness h;
  Client c(h.tcp());
  Follower whole(h.tcp());
  ASSERT_TRUE(whole.wait([](const auto& evs) { return !evs.empty(); }));
  const std::string snapshot_id = whole.copy().front().id;

  const std::string id = c.post("/v1/scans", planned_spec(6), "application/toml").json()["id"];
  std::vector<SseEvent> pieced;
  std::string last = snapshot_id;
  ASSERT_EQ(c.post("/v1/scans/" + id + "/start").status, 200);
  // Three connections, each dropped after two events, then one to the end.
  for (int part = 0; part < 4; ++part) {
    Client follower(h.tcp());
    int n = 0;
    follower.follow(last, [&](const SseEvent& e) {
      pieced.push_back(e);
      last = e.id;
      return part == 3 ? !(e.type == "scan" && data(e)["state"] == "completed") : ++n < 2;
    });
  }
  ASSERT_TRUE(whole.wait([&](const auto& evs) { return has_state(evs, id, "completed"); }));
  whole.stop();
  std::vector<SseEvent> expected = whole.copy();
  expected.erase(expected.begin());  // the snapshot the reconnecting client did not ask for
  while (!expected.empty() && expected.back().id != pieced.back().id) expected.pop_back();
  ASSERT_EQ(pieced.size(), expected.size());
  for (std::size_t k = 0; k < pieced.size(); ++k) {
    EXPECT_EQ(pieced[k].id, expected[k].id) << k;
    EXPECT_EQ(pieced[k].type, expected[k].type) << k;
    EXPECT_EQ(pieced[k].data, expected[k].data) << k;
  }
  int views = 0;
  for (const auto& e : pieced) views += e.type == "view";
  EXPECT_EQ(views, 6);
}

// The bus's window: within it a replay is exact; beyond it, or from an id it never gave, the
// stream says so with a snapshot marked as a gap.
TEST(EventBus, ReplaysWithinTheWindowAndMarksAGapBeyondIt) {
  EventBus bus(10);
  std::vector<std::uint64_t> ids;
  for (int k = 0; k < 25; ++k) ids.push_back(bus.publish("n", {{"k", k}}));
  for (std::size_t k = 1; k < ids.size(); ++k) EXPECT_EQ(ids[k], ids[k - 1] + 1);
  EXPECT_EQ(bus.last_id(), ids.back());
  auto b = bus.wait_after(ids[14], std::chrono::milliseconds(0));  // 15 ... 24 retained
  EXPECT_FALSE(b.gap);
  ASSERT_EQ(b.events.size(), 10u);
  EXPECT_EQ(b.events.front().data["k"], 15);
  b = bus.wait_after(ids[13], std::chrono::milliseconds(0));  // 14 is gone
  EXPECT_TRUE(b.gap);
  b = bus.wait_after(ids.back() + 5, std::chrono::milliseconds(0));  // never given
  EXPECT_TRUE(b.gap);
  b = bus.wait_after(3, std::chrono::milliseconds(0));  // an earlier goniod's
  EXPECT_TRUE(b.gap);
  b = bus.wait_after(ids.back(), std::chrono::milliseconds(1));  // nothing new: a timeout
  EXPECT_TRUE(b.events.empty());
  EXPECT_FALSE(b.gap);
  std::thread closer([&] { bus.close(); });
  b = bus.wait_after(ids.back(), std::chrono::seconds(60));
  closer.join();
  EXPECT_TRUE(b.closed);
}

// Over the stream: a reconnect from beyond the window gets a snapshot marked as a gap.
TEST(Api, AReconnectBeyondTheWindowGetsAGapSnapshot) {
  Harness h(Harness::small_config(), 2);
  Client c(h.tcp());
  for (int k = 0; k < 5; ++k) h.bus.publish("test", {{"k", k}});
  std::vector<SseEvent> got;
  c.follow("1", [&](const SseEvent& e) {
    got.push_back(e);
    return false;
  });
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].type, "snapshot");
  EXPECT_TRUE(data(got[0])["gap"].get<bool>());
  EXPECT_EQ(got[0].id, std::to_string(h.bus.last_id()));
  EXPECT_ERROR(c.get("/v1/events?last_event_id=12x"), 400, "bad_request", "Last-Event-ID: '12x' is not an event id");
}

TEST(Api, MutatingCallsOverTcpNeedTheToken) {
  Harness h;
  Client none(h.tcp("")), wrong(h.tcp("not-the-token")), right(h.tcp());
  Reply r = none.post("/v1/rig/estop");
  EXPECT_ERROR(r, 401, "unauthorized", "needs the header 'Authorization: Bearer <token>'");
  EXPECT_EQ(r.headers.count("WWW-Authenticate"), 1u);
  EXPECT_ERROR(wrong.post("/v1/scans", planned_spec(2), "application/toml"), 401, "unauthorized",
               "the bearer token is wrong");
  EXPECT_ERROR(wrong.del("/v1/scans/scan-0001"), 401, "unauthorized", "the bearer token is wrong");
  EXPECT_TRUE(h.engine->scans().empty()) << "a refused call created a scan";
  // GETs need none.
  EXPECT_EQ(none.get("/v1/scans").status, 200);
  EXPECT_EQ(none.get("/v1/status").status, 200);
  EXPECT_EQ(none.get("/v1/openapi.json").status, 200);
  EXPECT_EQ(right.post("/v1/scans", planned_spec(2), "application/toml").status, 201);
  // The socket needs none.
  Client local(h.unix_socket());
  EXPECT_EQ(local.post("/v1/scans", planned_spec(2), "application/toml").status, 201);
  // No CORS: no reply allows another origin (a preflight OPTIONS gets 405).
  r = none.get("/v1/status");
  EXPECT_EQ(r.status, 200);
  for (const auto& [k, v] : r.headers) EXPECT_NE(k.rfind("Access-Control-", 0), 0u) << k << ": " << v;
}

TEST(Api, TheTokenFileIsMadeOnceWithMode0600AndRefusedWhenOthersMayReadIt) {
  TempDir d;
  const fs::path file = d.path / "api-token";
  const std::string token = load_or_create_token(file);
  EXPECT_EQ(token.size(), 64u);
  struct stat st {};
  ASSERT_EQ(::stat(file.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  EXPECT_EQ(load_or_create_token(file), token);
  fs::permissions(file, fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read);
  try {
    load_or_create_token(file);
    FAIL() << "a group-readable token was taken";
  } catch (const ApiError& e) {
    EXPECT_TRUE(Contains(e.what(), "may be read by others: chmod 600 it")) << e.what();
  }
  const fs::path short_one = d.path / "short";
  std::ofstream(short_one) << "abc\n";
  fs::permissions(short_one, fs::perms::owner_read | fs::perms::owner_write);
  EXPECT_THROW(load_or_create_token(short_one), ApiError);
}

TEST(Api, ANonLoopbackBindWithoutTokensOrTlsIsRefusedAtLoad) {
  try {
    gdm::DaemonConfig::parse("[api]\nbind = \"0.0.0.0\"\n", "goniod.toml");
    FAIL() << "accepted";
  } catch (const base::ConfigError& e) {
    EXPECT_TRUE(Contains(e.what(),
                         "goniod.toml:2: api.bind: '0.0.0.0' is not a loopback address: serving it needs tokens_file "
                         "(or token_file) set"))
        << e.what();
  }
  try {
    gdm::DaemonConfig::parse("[api]\nbind = \"0.0.0.0\"\ntoken_file = \"/etc/gonio/token\"\n", "goniod.toml");
    FAIL() << "accepted";
  } catch (const base::ConfigError& e) {
    EXPECT_TRUE(Contains(e.what(),
                         "goniod.toml:2: api.bind: '0.0.0.0' is not a loopback address: serving it needs "
                         "tls_cert and tls_key, or insecure_plaintext = true"))
        << e.what();
  }
  try {
    gdm::DaemonConfig::parse("[api]\ntls_cert = \"c.pem\"\n", "goniod.toml");
    FAIL() << "accepted";
  } catch (const base::ConfigError& e) {
    EXPECT_TRUE(Contains(e.what(), "goniod.toml:2: api.tls_cert: tls_cert and tls_key go together")) << e.what();
  }
  const auto ok = gdm::DaemonConfig::parse(
      "[api]\nbind = \"0.0.0.0\"\ntoken_file = \"/etc/gonio/token\"\ninsecure_plaintext = true\n", "goniod.toml");
  EXPECT_EQ(ok.api.token_file, "/etc/gonio/token");
  EXPECT_TRUE(ok.api.insecure_plaintext);
  const auto tls = gdm::DaemonConfig::parse(
      "[api]\nbind = \"::\"\ntokens_file = \"/etc/gonio/tokens.toml\"\ntls_cert = \"/etc/gonio/c.pem\"\n"
      "tls_key = \"/etc/gonio/k.pem\"\n",
      "goniod.toml");
  EXPECT_EQ(tls.api.tls_key, "/etc/gonio/k.pem");
  EXPECT_EQ(tls.api.tokens_file, "/etc/gonio/tokens.toml");
  EXPECT_EQ(gdm::DaemonConfig::parse("[api]\nbind = \"127.0.0.2\"\n", "g.toml").api.bind, "127.0.0.2");
  EXPECT_FALSE(gdm::is_loopback("127.evil.example"));
  EXPECT_TRUE(gdm::is_loopback("::1"));
  try {
    gdm::DaemonConfig::parse("[api]\nport = 7341\nthreds = 4\n", "goniod.toml");
    FAIL() << "accepted";
  } catch (const base::ConfigError& e) {
    EXPECT_TRUE(Contains(e.what(), "goniod.toml:3: api.threds: unknown key")) << e.what();
  }
  try {
    gdm::DaemonConfig::parse("[api]\nthreads = 4\nmax_event_clients = 4\n", "goniod.toml");
    FAIL() << "accepted";
  } catch (const base::ConfigError& e) {
    EXPECT_TRUE(Contains(e.what(), "goniod.toml:3: api.max_event_clients: must be fewer than threads (4)")) << e.what();
  }
  const auto bundled = gdm::DaemonConfig::load(GONIO_SOURCE_DIR "/config/goniod.toml");
  EXPECT_EQ(bundled.api.port, 7341);
  EXPECT_EQ(bundled.api.max_body_bytes, 1048576u);
}

TEST(Api, BadInputIsRefusedNamingTheProblem) {
  TempDir meshes;
  fs::copy_file(GONIO_TEST_DATA_DIR "/duck.obj", meshes.path / "duck.obj");
  fs::create_symlink("/etc/passwd", meshes.path / "escape.obj");
  gdm::ApiConfig config = Harness::small_config();
  config.mesh_dirs = {meshes.path};
  Harness h(config);
  Client c(h.tcp());
  EXPECT_ERROR(c.post("/v1/rig/jog", "{\"axis\": \"turntable\", "), 400, "bad_json",
               "the body is not JSON goniod can read");
  EXPECT_ERROR(c.post("/v1/rig/jog", "[1, 2]"), 400, "bad_json", "the body must be a JSON object");
  EXPECT_ERROR(c.post("/v1/rig/jog", std::string(100, '[') + std::string(100, ']')), 400, "bad_json",
               "nested deeper than 16");
  EXPECT_ERROR(c.post("/v1/rig/jog", R"({"axis": 1, "degrees": 2})"), 400, "bad_request",
               "axis: must be a string, not 1");
  EXPECT_ERROR(c.post("/v1/rig/jog", R"({"axis": "turntable", "degrees": "2"})"), 400, "bad_request",
               "degrees: must be a number, not \"2\"");
  EXPECT_ERROR(c.post("/v1/rig/jog", R"({"axis": "turntable", "degrees": 1e400})"), 400, "bad_json",
               "number overflow parsing '1e400'");
  EXPECT_ERROR(c.post("/v1/rig/jog", R"({"axis": "turntable", "degrees": 1e300})"), 400, "bad_request",
               "degrees: 1e+300 is out of range [-360, 360]");
  EXPECT_ERROR(c.post("/v1/rig/jog", R"({"axis": "turntable"})"), 400, "bad_request", "degrees: missing");
  EXPECT_ERROR(c.post("/v1/rig/jog", R"({"axis": "turntable", "degrees": 1, "speed": 3})"), 400, "bad_request",
               "speed: unknown key");
  EXPECT_ERROR(c.post("/v1/rig/move", R"({"camera": [0, 0, 0], "light": [0, 1, 1]})"), 400, "bad_request",
               "camera is zero: it has no direction");
  EXPECT_ERROR(c.post("/v1/rig/move", R"({"camera": [1, 0], "light": [0, 1, 1]})"), 400, "bad_request",
               "camera must be an array of 3 numbers");
  EXPECT_ERROR(c.post("/v1/rig/capture", R"({"hdr_frames": 99})"), 400, "bad_request",
               "hdr_frames: 99 is out of range [1, 15]");
  EXPECT_ERROR(c.post("/v1/rig/home", "{\"now\": true}"), 400, "bad_request", "this call takes no body");
  EXPECT_ERROR(c.post("/v1/scans", "[object\nmesh = 1", "application/toml"), 400, "bad_spec", "request:1:");
  EXPECT_ERROR(c.post("/v1/scans", "[object]\nmesh = 3\n", "application/toml"), 400, "bad_spec",
               "request:2: object.mesh: must be a string");
  EXPECT_ERROR(c.post("/v1/scans", "[object]\nmesh = \"torus\"\n[budget]\nviews = \"many\"\n", "application/toml"), 400,
               "bad_spec", "request:4: budget.views: must be an integer");
  // Mesh paths: inside [api] mesh_dirs only, however they are spelled.
  const std::string traversal = "[object]\nmesh = \"../../../../etc/passwd\"\n";
  EXPECT_ERROR(c.post("/v1/scans", traversal, "application/toml"), 403, "mesh_not_allowed",
               "is outside the mesh folders");
  EXPECT_ERROR(c.post("/v1/scans", "[object]\nmesh = \"/etc/passwd\"\n", "application/toml"), 403, "mesh_not_allowed",
               "'/etc/passwd' is outside the mesh folders");
  EXPECT_ERROR(c.post("/v1/scans", "[object]\nmesh = \"escape.obj\"\n", "application/toml"), 403, "mesh_not_allowed",
               "is outside the mesh folders");
  Reply r = c.post("/v1/scans", "[object]\nmesh = \"duck.obj\"\n", "application/toml");
  EXPECT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(h.engine->scans().size(), 1u);
  // Too large a body (not an upload): 413.
  EXPECT_ERROR(c.post("/v1/scans", std::string(70 * 1024, '#'), "application/toml"), 413, "body_too_large",
               "over the size limit");
  // Routes that do not exist, and methods a route does not take.
  EXPECT_ERROR(c.get("/v1/nothing"), 404, "no_route", "no route GET /v1/nothing");
  EXPECT_ERROR(c.get("/favicon.ico"), 404, "no_route", "no route GET /favicon.ico");
  EXPECT_ERROR(c.del("/v1/status"), 405, "method_not_allowed", "DELETE is not allowed on /v1/status (allowed: GET)");
  EXPECT_ERROR(c.get("/v1/scans/scan-9999"), 404, "no_scan", "there is no scan 'scan-9999'");
  EXPECT_ERROR(c.post("/v1/scans/scan-9999/start"), 404, "no_scan", "there is no scan 'scan-9999'");
  EXPECT_ERROR(c.get("/v1/scans/..%2f..%2fetc/views/0/frame.png"), 404, "no_route", "no route");
  EXPECT_ERROR(c.get("/v1/scans/../views/0/frame.png"), 404, "no_scan", "there is no scan '..'");
}

}  // namespace
}  // namespace gonio::api::test

namespace gonio::api::test {
namespace {

// Each view's way through the engine as events: planned, moving, captured, committed, in that
// order and with the same directions; then the planner's uncertainty on the mesh after the last.
TEST(Api, EachViewIsPlannedMovedCapturedAndCommittedAndItsUncertaintyPaintedOnTheMesh) {
  REQUIRE_GL();
  Harness h;
  Client c(h.tcp());
  Follower events(h.tcp());
  constexpr int kViews = 4;
  Reply r = c.post("/v1/scans", planned_spec(kViews), "application/toml");
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string id = r.json()["id"];
  EXPECT_ERROR(c.get("/v1/scans/" + id + "/surface"), 404, "no_surface", "has planned no view since goniod started");
  EXPECT_ERROR(c.get("/v1/scans/scan-9999/surface"), 404, "no_scan", "there is no scan 'scan-9999'");
  ASSERT_EQ(c.post("/v1/scans/" + id + "/start").status, 200);
  ASSERT_TRUE(events.wait([&](const auto& evs) { return has_state(evs, id, "completed"); }));

  const auto evs = events.copy();
  const std::vector<std::string> stages = {"view_planned", "view_moving", "view_captured", "view"};
  std::vector<std::vector<std::size_t>> at(kViews);  // per view, where each stage's event came
  std::vector<std::vector<json>> seen(kViews);
  for (std::size_t e = 0; e < evs.size(); ++e) {
    const auto s = std::find(stages.begin(), stages.end(), evs[e].type);
    if (s == stages.end()) continue;
    const json d = data(evs[e]);
    ASSERT_EQ(d["scan"], id);
    const int k = d["index"];
    ASSERT_TRUE(k >= 0 && k < kViews) << d.dump();
    EXPECT_EQ(d["total"], kViews);
    if (evs[e].type != "view") {
      EXPECT_EQ(d["stage"], evs[e].type.substr(5));
    }
    EXPECT_EQ(static_cast<std::size_t>(s - stages.begin()), at[k].size())
        << "view " << k << ": " << evs[e].type << " out of order";
    at[k].push_back(e);
    seen[k].push_back(d);
  }
  for (int k = 0; k < kViews; ++k) {
    ASSERT_EQ(at[k].size(), stages.size()) << "view " << k;
    for (const auto& d : seen[k]) {
      EXPECT_EQ(d["camera"], seen[k][0]["camera"]) << "view " << k;
      EXPECT_EQ(d["light"], seen[k][0]["light"]) << "view " << k;
      EXPECT_EQ(d["joints_deg"], seen[k][0]["joints_deg"]) << "view " << k;
    }
    if (k == 0) continue;
    EXPECT_LT(at[k - 1][0], at[k][0]) << "planned out of order";
    EXPECT_LT(at[k - 1][2], at[k][1]) << "the gantry moves to view " << k << " before view " << k - 1 << " is captured";
  }

  // The surface after the last view: the torus's mesh, a value per triangle, full rank where the
  // view event says (per texel there, per triangle here: close, not equal).
  r = c.get("/v1/scans/" + id + "/surface");
  ASSERT_EQ(r.status, 200) << r.body;
  const json s = r.json();
  EXPECT_EQ(s["index"], kViews - 1);
  EXPECT_EQ(s["views_done"], kViews);
  EXPECT_EQ(s["parameters"], 4);
  const std::size_t T = s["triangles"].size() / 3, V = s["positions"].size() / 3;
  EXPECT_EQ(T, 48u * 24u * 2u);
  EXPECT_EQ(V, 48u * 24u);
  ASSERT_EQ(s["rank"].size(), T);
  ASSERT_EQ(s["log10_cov"].size(), T);
  for (const auto& p : s["positions"]) EXPECT_LE(std::abs(p.get<double>()), 1.0 + 1e-4);
  for (const auto& v : s["triangles"]) EXPECT_LT(v.get<std::size_t>(), V);
  std::size_t full = 0;
  double rank_sum = 0;
  const bool any_full = s["log10_cov_range"].is_array();
  const double lo = any_full ? s["log10_cov_range"][0].get<double>() : 0.0,
               hi = any_full ? s["log10_cov_range"][1].get<double>() : 0.0;
  for (std::size_t t = 0; t < T; ++t) {
    const int rank = s["rank"][t];
    EXPECT_TRUE(rank >= 0 && rank <= 4);
    rank_sum += rank;
    EXPECT_EQ(s["log10_cov"][t].is_null(), rank < 4) << "triangle " << t;
    if (rank < 4) continue;
    ++full;
    const double v = s["log10_cov"][t];
    EXPECT_TRUE(v >= lo - 1e-3 && v <= hi + 1e-3) << v;
  }
  EXPECT_EQ(any_full, full > 0);
  const json& metrics = seen[kViews - 1][3]["metrics"];
  const double texels_full = metrics["rank_fraction"][4], texels_mean_rank = metrics["mean_rank"];
  std::printf(
      "after %d views: mean rank %.2f of texels, %.2f of triangles; full rank %.1f%% of texels, %.1f%% of triangles\n",
      kViews, texels_mean_rank, rank_sum / T, 100 * texels_full, 100.0 * full / T);
  EXPECT_GT(rank_sum / T, 0.5) << "four views raise the rank";
  EXPECT_NEAR(rank_sum / T, texels_mean_rank, 0.3);
  EXPECT_NEAR(static_cast<double>(full) / T, texels_full, 0.1);
}

// A full disk mid-scan (the journal's own file system): the scan pauses naming it, goniod goes on
// answering, /v1/status says what the journal could not take and a resume is refused; once space
// returns the held pause is journalled, and a resume completes the scan with every view once.
TEST(Api, AFullDiskPausesTheScanWhileGoniodGoesOnServing) {
  REQUIRE_GL();
  gonio::test::SmallJournalDisk disk;
  REQUIRE_SMALL_DISK(disk);
  Harness h(Harness::small_config(), 4096, disk.state.at);
  Client c(h.tcp());
  Follower events(h.tcp());
  const std::string id = c.post("/v1/scans", planned_spec(4), "application/toml").json()["id"];
  h.gate.arm(1);
  ASSERT_EQ(c.post("/v1/scans/" + id + "/start").status, 200);
  ASSERT_TRUE(h.gate.wait_held());
  disk.fill();
  h.gate.release();
  ASSERT_TRUE(events.wait([&](const auto& evs) { return has_state(evs, id, "paused"); }));
  const nlohmann::json scan = c.get("/v1/scans/" + id).json();
  EXPECT_TRUE(Contains(scan["message"].get<std::string>(), "fault: storage: journalling view 2 failed")) << scan;
  const nlohmann::json status = c.get("/v1/status").json();
  EXPECT_EQ(status["storage"]["ok"], false) << status;
  EXPECT_TRUE(Contains(status["storage"].value("message", ""), "database or disk is full")) << status;
  // Refused before it acts: not even its audit entry can be written.
  EXPECT_ERROR(c.post("/v1/scans/" + id + "/resume"), 503, "storage",
               "cannot record this call in its audit trail, so did nothing: journal: database or disk is full");
  EXPECT_EQ(h.engine->info(id).state, gdm::ScanState::paused);

  disk.free();
  // The held state is written again every second.
  ASSERT_TRUE(
      poll_until([&] { return c.get("/v1/status").json()["storage"]["ok"] == true; }, std::chrono::milliseconds(20)));
  ASSERT_EQ(c.post("/v1/scans/" + id + "/resume").status, 200);
  ASSERT_TRUE(events.wait([&](const auto& evs) { return has_state(evs, id, "completed"); }));
  const nlohmann::json views = c.get("/v1/scans/" + id + "/views").json()["views"];
  ASSERT_EQ(views.size(), 4u);
  for (int k = 0; k < 4; ++k) EXPECT_EQ(views[k]["index"], k);
}

}  // namespace
}  // namespace gonio::api::test
