// A scan's mesh uploaded with it (POST /v1/scans as multipart/form-data): kept in the state dir
// and read before the scan is made; refusals name the problem and leave nothing behind.

#include <fstream>

#include "api_harness.h"

namespace gonio::api::test {
namespace {

using nlohmann::json;

// One part of a multipart/form-data body.
struct Part {
  std::string name, filename, content;
};
std::string multipart(const std::vector<Part>& parts, const std::string& boundary) {
  std::string b;
  for (const auto& p : parts) {
    b += "--" + boundary + "\r\nContent-Disposition: form-data; name=\"" + p.name + "\"";
    if (!p.filename.empty()) b += "; filename=\"" + p.filename + "\"";
    b += "\r\nContent-Type: application/octet-stream\r\n\r\n" + p.content + "\r\n";
  }
  return b + "--" + boundary + "--\r\n";
}

std::size_t entries(const fs::path& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) return 0;
  return static_cast<std::size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator()));
}

// A scan whose mesh comes with it: kept in the state dir, read before the scan is made; a bad
// mesh, a big one, a bad name or a spec that names another file are refused naming the problem,
// and leave nothing behind.
TEST(Api, AMeshUploadedWithItsScanIsKeptOrRefusedNamingTheProblem) {
  Harness h;
  Client c(h.tcp());
  const std::string boundary = "gonio-test-boundary";
  const std::string type = "multipart/form-data; boundary=" + boundary;
  auto upload = [&](const std::vector<Part>& parts, Client& client) {
    return client.post("/v1/scans", multipart(parts, boundary), type);
  };
  std::ifstream f(GONIO_TEST_DATA_DIR "/duck.obj", std::ios::binary);
  const std::string duck((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  ASSERT_GT(duck.size(), 64u * 1024) << "the duck is meant to be over max_body_bytes";
  const std::string spec =
      "name = \"duck\"\n[object]\nmesh = \"duck.obj\"\nunits = \"mm\"\nup = \"y\"\n[budget]\nviews = 3\n";
  const fs::path uploads = h.dir.path / "state" / "uploads";

  Reply r = upload({{"spec", "", spec}, {"mesh", "duck.obj", duck}}, c);
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string id = r.json()["id"];
  EXPECT_EQ(r.json()["name"], "duck");
  ASSERT_EQ(entries(uploads), 1u);
  const fs::path kept = fs::directory_iterator(uploads)->path() / "duck.obj";
  std::ifstream k(kept, std::ios::binary);
  EXPECT_TRUE(std::string((std::istreambuf_iterator<char>(k)), std::istreambuf_iterator<char>()) == duck);
  EXPECT_TRUE(Contains(h.engine->journal().scan(id)->spec, kept.string()))
      << "the spec as accepted names the kept file";
  r = c.post("/v1/scans/" + id + "/validate");
  EXPECT_EQ(r.status, 200) << r.body;

  // Refusals: nothing more is kept.
  EXPECT_ERROR(
      upload({{"spec", "", "[object]\nmesh = \"bad.obj\"\n"}, {"mesh", "bad.obj", "v 0 0 0\nv 1 0 0\nf 1 2 7\n"}}, c),
      422, "bad_mesh", "mesh 'bad.obj': line 3:");
  EXPECT_ERROR(upload({{"spec", "", "[object]\nmesh = \"nan.obj\"\n"},
                       {"mesh", "nan.obj", "v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"}},
                      c),
               422, "bad_mesh", "mesh 'nan.obj': line 1:");
  EXPECT_ERROR(upload({{"spec", "", "[object]\nmesh = \"empty.obj\"\n"}, {"mesh", "empty.obj", "# nothing\n"}}, c), 422,
               "bad_mesh", "mesh 'empty.obj': the file has no faces");
  EXPECT_ERROR(
      upload({{"spec", "", "[object]\nmesh = \"big.obj\"\n"}, {"mesh", "big.obj", std::string((1 << 20) + 1, 'v')}}, c),
      413, "mesh_too_large", "'big.obj' has 1048577 bytes, over the limit of 1048576 ([api] max_mesh_bytes)");
  EXPECT_ERROR(upload({{"spec", "", "[object]\nmesh = \"duck.txt\"\n"}, {"mesh", "duck.txt", duck}}, c), 422,
               "bad_mesh", "is not .obj, .ply, .off or .stl");
  EXPECT_ERROR(upload({{"spec", "", spec}, {"mesh", "../duck.obj", duck}}, c), 422, "bad_mesh",
               "must be a plain file name");
  EXPECT_ERROR(upload({{"spec", "", spec}, {"mesh", ".duck.obj", duck}}, c), 422, "bad_mesh",
               "must be a plain file name");
  EXPECT_ERROR(upload({{"spec", "", "[object]\nmesh = \"other.obj\"\n"}, {"mesh", "duck.obj", duck}}, c), 400,
               "bad_request", "'other.obj' is not the uploaded file: give mesh = \"duck.obj\"");
  EXPECT_ERROR(upload({{"spec", "", "[object]\nmesh = \"torus\"\n"}, {"mesh", "duck.obj", duck}}, c), 400,
               "bad_request", "is not the uploaded file");
  EXPECT_ERROR(upload({{"mesh", "duck.obj", duck}}, c), 400, "bad_request", "needs one part 'spec'");
  EXPECT_ERROR(upload({{"spec", "", spec}, {"mesh", "duck.obj", duck}, {"extra", "", "x"}}, c), 400, "bad_request",
               "part 'extra': unknown");
  EXPECT_ERROR(upload({{"spec", "", "[object\n"}, {"mesh", "duck.obj", duck}}, c), 400, "bad_spec", "spec:1:");
  Client anonymous(h.tcp(""));
  EXPECT_ERROR(upload({{"spec", "", spec}, {"mesh", "duck.obj", duck}}, anonymous), 401, "unauthorized",
               "Authorization: Bearer");
  EXPECT_EQ(entries(uploads), 1u) << "a refused upload left files behind";
  // The upload's larger limit is the upload's alone: any other body over max_body_bytes is refused.
  EXPECT_ERROR(c.post("/v1/scans", std::string(100 * 1024, ' '), "application/toml"), 413, "body_too_large",
               "max_body_bytes");
  EXPECT_ERROR(c.post("/v1/rig/jog", std::string(100 * 1024, ' ')), 413, "body_too_large", "max_body_bytes");
  EXPECT_EQ(h.engine->scans().size(), 1u);
}

// A deleted scan takes its uploaded mesh with it; an upload no scan refers to (its scan deleted
// while goniod was down, a crash mid-upload) is removed when goniod starts.
TEST(Api, UploadsGoWithTheirScansAndOrphansAtStart) {
  const std::string boundary = "gonio-test-boundary";
  const std::string type = "multipart/form-data; boundary=" + boundary;
  const std::string cube = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
  auto spec = [](const std::string& file) {
    return "[object]\nmesh = \"" + file + "\"\nunits = \"mm\"\n[budget]\nviews = 2\n";
  };
  auto h = std::make_unique<Harness>();
  const fs::path uploads = h->dir.path / "state" / "uploads";
  std::string kept, gone;
  {
    Client c(h->tcp());
    kept = c.post("/v1/scans", multipart({{"spec", "", spec("a.obj")}, {"mesh", "a.obj", cube}}, boundary), type)
               .json()["id"];
    gone = c.post("/v1/scans", multipart({{"spec", "", spec("b.obj")}, {"mesh", "b.obj", cube}}, boundary), type)
               .json()["id"];
    ASSERT_EQ(entries(uploads), 2u);
    ASSERT_EQ(Client(h->tcp(kAdminToken)).del("/v1/scans/" + gone).status, 200);
    EXPECT_EQ(entries(uploads), 1u) << "the deleted scan's upload stayed";
  }
  // Debris of an upload cut short, and of a scan the journal no longer has.
  fs::create_directories(uploads / "0123456789abcdef");
  std::ofstream(uploads / "0123456789abcdef" / "c.obj") << cube;
  h->server.reset();  // goniod started again on the same state
  h->server = std::make_unique<ApiServer>(*h->engine, h->bus, [&] {
    ServerOptions s;
    s.config = Harness::small_config();
    s.config.port = 0;
    s.tokens = test_tokens();
    s.socket = h->dir.path / "goniod.sock";
    s.uploads = uploads;
    return s;
  }());
  EXPECT_EQ(entries(uploads), 1u) << "the orphaned upload stayed";
  EXPECT_FALSE(fs::exists(uploads / "0123456789abcdef"));
  Client c(h->tcp());
  EXPECT_EQ(c.post("/v1/scans/" + kept + "/validate").status, 200) << "the kept scan lost its mesh";
}

// A body over every limit is refused naming the limit it hit: an upload's mesh limit, or the
// body limit of any other request.
TEST(Api, EachRefusedBodyNamesTheLimitItHit) {
  Harness h;  // max_body_bytes 64 KiB, max_mesh_bytes 1 MiB
  Client c(h.tcp());
  const std::string boundary = "gonio-test-boundary";
  const std::string huge = multipart(
      {{"spec", "", "[object]\nmesh = \"big.obj\"\n"}, {"mesh", "big.obj", std::string(2 << 20, 'v')}}, boundary);
  EXPECT_ERROR(c.post("/v1/scans", huge, "multipart/form-data; boundary=" + boundary), 413, "mesh_too_large",
               "max_mesh_bytes");
  EXPECT_ERROR(c.post("/v1/scans", std::string(2 << 20, ' '), "application/toml"), 413, "body_too_large",
               "max_body_bytes, 65536 bytes");
}

// A control byte a client sent is quoted visibly, never cutting the message where it stands.
TEST(Api, ControlBytesInWhatAClientSentAreQuotedVisibly) {
  Harness h;
  Client c(h.tcp());
  EXPECT_ERROR(c.post("/v1/scans", std::string("[object]\nmesh = \"duck\\u0000.obj\"\n"), "application/toml"), 400,
               "bad_spec", "'duck\\0.obj' holds a control character");
  EXPECT_ERROR(c.post("/v1/rig/jog", R"({"axis": "turn\u0000table\u001b[31m", "degrees": 1})"), 400, "bad_request",
               "axis: 'turn\\0table\\x1b[31m' holds a control character");
  EXPECT_ERROR(c.get("/v1/scans/scan%00x"), 404, "no_scan", "scan\\0x");
  EXPECT_ERROR(c.get("/v1/scans/scan%0ax"), 404, "no_route", "/v1/scans/scan\\nx");
}

}  // namespace
}  // namespace gonio::api::test
