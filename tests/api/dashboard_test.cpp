// The dashboard in a real browser: headless Chromium, driven by dashboard_test.cjs (puppeteer-core),
// loads GET / from goniod's API on the simulated rig, a scan is started by a click on the page's
// start button, and the page's view count, its surface picture (screenshots, pixels counted) and
// the scan's state are checked as the views complete. Skipped where there is no chromium.

#include <png.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>
#include <algorithm>

#include <cstring>

#include "api_harness.h"
#include "test_pki.h"

extern char** environ;

namespace gonio::api::test {
namespace {

using nlohmann::json;

struct Rgba {
  int width = 0, height = 0;
  std::vector<unsigned char> px;  // 4 per pixel
};

// A PNG as 8-bit RGBA (libpng's simplified API); empty where it cannot be read.
Rgba read_rgba(const fs::path& path) {
  Rgba out;
  png_image image{};
  image.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_file(&image, path.c_str())) return out;
  image.format = PNG_FORMAT_RGBA;
  out.px.resize(PNG_IMAGE_SIZE(image));
  if (!png_image_finish_read(&image, nullptr, out.px.data(), 0, nullptr)) return {};
  out.width = static_cast<int>(image.width);
  out.height = static_cast<int>(image.height);
  return out;
}

// The surface picture's pixels: object (not the white background), and of those black (a
// triangle below full rank) or coloured.
struct Counts {
  int object = 0, black = 0, coloured = 0;
};
Counts count(const Rgba& im) {
  Counts c;
  for (std::size_t i = 0; i + 3 < im.px.size(); i += 4) {
    const int r = im.px[i], g = im.px[i + 1], b = im.px[i + 2];
    if (r > 240 && g > 240 && b > 240) continue;
    ++c.object;
    if (std::max({r, g, b}) < 24) {
      ++c.black;
    } else if (std::max({r, g, b}) - std::min({r, g, b}) > 40) {
      ++c.coloured;  // the label's grey text is neither
    }
  }
  return c;
}

// The top and bottom halves of a picture (its two rows).
std::pair<Rgba, Rgba> halves(const Rgba& im) {
  Rgba top, bottom;
  top.width = bottom.width = im.width;
  top.height = im.height / 2;
  bottom.height = im.height - top.height;
  const std::size_t split = static_cast<std::size_t>(top.height) * im.width * 4;
  top.px.assign(im.px.begin(), im.px.begin() + static_cast<std::ptrdiff_t>(split));
  bottom.px.assign(im.px.begin() + static_cast<std::ptrdiff_t>(split), im.px.end());
  return {top, bottom};
}

// Pixels that differ (any channel by more than 16) between two pictures of one size.
int differing(const Rgba& a, const Rgba& b) {
  int n = 0;
  for (std::size_t i = 0; i + 3 < a.px.size() && i + 3 < b.px.size(); i += 4)
    for (int k = 0; k < 3; ++k)
      if (std::abs(a.px[i + k] - b.px[i + k]) > 16) {
        ++n;
        break;
      }
  return n;
}

// The browser's driver as a child process; its stdout read line by line, each wait bounded.
class Driver {
 public:
  explicit Driver(const std::vector<std::string>& args) {
    int out[2];
    if (::pipe(out) != 0) return;
    std::vector<std::string> env;
    for (char** e = environ; *e; ++e)
      if (std::strncmp(*e, "NODE_PATH=", 10) != 0) env.push_back(*e);
    env.push_back("NODE_PATH=" GONIO_NODE_PATH);
    env.push_back("GONIO_CHROMIUM=" GONIO_CHROMIUM);
    std::vector<char*> envp, argv;
    for (auto& e : env) envp.push_back(e.data());
    envp.push_back(nullptr);
    std::vector<std::string> a = args;
    for (auto& s : a) argv.push_back(s.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, out[1], STDOUT_FILENO);
    posix_spawn_file_actions_addclose(&fa, out[0]);
    if (posix_spawn(&pid_, a[0].c_str(), &fa, nullptr, argv.data(), envp.data()) != 0) pid_ = -1;
    posix_spawn_file_actions_destroy(&fa);
    ::close(out[1]);
    fd_ = out[0];
  }
  ~Driver() {
    if (pid_ > 0 && !waited_) {
      ::kill(pid_, SIGTERM);
      ::waitpid(pid_, nullptr, 0);
    }
    if (fd_ >= 0) ::close(fd_);
  }
  Driver(const Driver&) = delete;
  Driver& operator=(const Driver&) = delete;

  bool started() const { return pid_ > 0; }
  // The next line (without its newline); empty at the end of its output or after `within`.
  std::string line(std::chrono::seconds within) {
    const auto deadline = std::chrono::steady_clock::now() + within;
    for (;;) {
      if (const auto nl = buffer_.find('\n'); nl != std::string::npos) {
        std::string l = buffer_.substr(0, nl);
        buffer_.erase(0, nl + 1);
        return l;
      }
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) return {};
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) return {};
      char buf[4096];
      const ssize_t n = ::read(fd_, buf, sizeof buf);
      if (n <= 0) return {};
      buffer_.append(buf, static_cast<std::size_t>(n));
    }
  }
  // Its exit status; -1 where it did not exit normally.
  int wait() {
    int status = 0;
    ::waitpid(pid_, &status, 0);
    waited_ = true;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }

 private:
  pid_t pid_ = -1;
  int fd_ = -1;
  bool waited_ = false;
  std::string buffer_;
};

// The JSON after `word ` on a line of the driver's, or null.
json report(const std::string& line, const std::string& word) {
  if (line.rfind(word + " ", 0) != 0) return nullptr;
  return json::parse(line.substr(word.size() + 1), nullptr, false);
}

TEST(ApiDashboard, AScanStartedOnThePageShowsItsViewsAndTheUncertaintyShrinking) {
  if (!fs::exists(GONIO_CHROMIUM))
    GTEST_SKIP() << "no chromium at '" GONIO_CHROMIUM
                    "': the dashboard's browser test needs Debian's chromium (.ci/install-deps)";
  ASSERT_TRUE(fs::exists(GONIO_NODE)) << "no node ('" GONIO_NODE "'): run .ci/install-deps";
  ASSERT_TRUE(fs::exists(GONIO_NODE_PATH "/puppeteer-core"))
      << "no puppeteer-core under '" GONIO_NODE_PATH "': run .ci/install-deps (npm puppeteer-core)";
  constexpr int kViews = 8;
  // Over https, as a lab reaches goniod off loopback: Chromium trusts the test certificate's
  // key alone (pinned by its hash), not every certificate.
  Pki pki;
  ASSERT_TRUE(pki.made) << "openssl could not make the test certificates";
  Harness h(Harness::small_config(), 4096, {}, {pki.cert, pki.key});
  Endpoint tls = h.tcp();
  tls.tls = true;
  tls.ca_file = pki.ca;
  Client c(tls);
  Reply r = c.post("/v1/scans", planned_spec(kViews), "application/toml");
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string id = r.json()["id"];

  // The page's own resources, as a browser gets them.
  r = c.get("/");
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(r.content_type, "text/html; charset=utf-8");
  EXPECT_TRUE(Contains(r.body, "<script src=\"/dashboard.js\""));
  EXPECT_EQ(c.get("/dashboard.js").status, 200);
  EXPECT_EQ(c.get("/dashboard.css").status, 200);

  TempDir out;
  h.gate.arm(1);  // held once the second view is committed: the page has seen exactly one
  const auto t0 = std::chrono::steady_clock::now();
  Driver driver({GONIO_NODE, GONIO_SOURCE_DIR "/tests/api/dashboard_test.cjs",
                 "https://127.0.0.1:" + std::to_string(h.server->port()) + "/", kAdminToken, id, std::to_string(kViews),
                 out.path.string(), pki.spki_hash()});
  ASSERT_TRUE(driver.started());

  const json held = report(driver.line(std::chrono::seconds(120)), "held");
  ASSERT_TRUE(held.is_object()) << "the page did not show the first view (the driver's error is above)";
  ASSERT_TRUE(h.gate.wait_held());
  const auto t_held = std::chrono::steady_clock::now();
  // Before the click the scan was only created: the click, not the test, started it.
  EXPECT_EQ(held["before"]["views"], 0);
  EXPECT_TRUE(Contains(held["before"]["state"].get<std::string>(), "created")) << held.dump();
  const json& first = held["first"];
  EXPECT_EQ(first["protocol"], "https:");
  // The audit, for the admin's token: the click that started the scan, by 'ada', newest first.
  ASSERT_FALSE(first["audit"].empty()) << first.dump();
  EXPECT_TRUE(Contains(first["audit"][0].get<std::string>(), "ada POST /v1/scans/{id}/start " + id + " → ok"))
      << first["audit"].dump();
  EXPECT_EQ(first["views"], 1);
  EXPECT_EQ(first["view_count_text"], "1 / " + std::to_string(kViews));
  EXPECT_TRUE(Contains(first["state"].get<std::string>(), "running")) << first.dump();
  EXPECT_TRUE(Contains(first["eta"].get<std::string>(), " s")) << "no ETA while running: " << first.dump();
  EXPECT_TRUE(Contains(first["rig"].get<std::string>(), "turntable")) << first.dump();
  EXPECT_GE(first["surface_index"].get<int>(), 0);
  EXPECT_EQ(first["frame"], "/v1/scans/" + id + "/views/0/frame.png");
  EXPECT_GT(first["frame_loaded"].get<int>(), 0);
  EXPECT_GT(first["frame_lit"].get<double>(), 0.05) << "the first frame is drawn black";
  EXPECT_EQ(first["message"], "") << "the page reported a refusal";
  h.gate.release();

  const json done = report(driver.line(std::chrono::seconds(120)), "done");
  ASSERT_TRUE(done.is_object()) << "the page did not show the scan completed (the driver's error is above)";
  EXPECT_EQ(driver.wait(), 0);
  const json& last = done["last"];
  EXPECT_EQ(last["views"], kViews);
  EXPECT_EQ(last["view_count_text"], std::to_string(kViews) + " / " + std::to_string(kViews));
  EXPECT_EQ(last["surface_index"], kViews - 1);
  EXPECT_EQ(last["frame"], "/v1/scans/" + id + "/views/" + std::to_string(kViews - 1) + "/frame.png");
  EXPECT_GT(last["frame_lit"].get<double>(), 0.05) << "the last frame is drawn black";
  EXPECT_EQ(done["errors"], json::array()) << "the page's script failed";
  EXPECT_EQ(h.engine->info(id).state, gdm::ScanState::completed);
  // The fit after the last view, as its report says: texels fitted on their own, through their
  // cluster and not at all; a row per cluster with its lobes; the two maps at the atlas's size.
  const json& fit = last["fit"];
  r = Client(tls).get("/v1/scans/" + id + "/fit/report.json");  // the first client's connection has idled out
  ASSERT_EQ(r.status, 200) << r.body;
  const json report_json = r.json();
  const int texels = report_json["texels"], own = report_json["fitted_texels"],
            through = report_json["fitted_through_clusters"];
  std::printf("fit panel: %s; %zu cluster rows\n", fit["summary"].get<std::string>().c_str(), fit["clusters"].size());
  EXPECT_EQ(fit["counts"]["texels"], texels);
  EXPECT_EQ(fit["counts"]["own"], own);
  EXPECT_EQ(fit["counts"]["through"], through);
  EXPECT_EQ(fit["counts"]["none"], texels - own - through);
  EXPECT_GT(own, 0);
  EXPECT_TRUE(Contains(fit["summary"].get<std::string>(), "fitted on their own")) << fit.dump();
  ASSERT_EQ(fit["clusters"].size(), report_json["clusters"].size()) << fit.dump();
  for (std::size_t k = 0; k < fit["clusters"].size(); ++k) {
    const json& row = fit["clusters"][k];
    EXPECT_EQ(row[1], std::to_string(report_json["clusters"][k]["texels"].get<int>()));
    const std::string lobes = row[3];
    EXPECT_EQ(static_cast<std::size_t>(std::count(lobes.begin(), lobes.end(), '(')),
              report_json["clusters"][k]["lobes"].size())
        << row.dump();
  }
  EXPECT_EQ(fit["mask"], "/v1/scans/" + id + "/fit/fitted.png?views=" + std::to_string(kViews));
  EXPECT_EQ(fit["mask_width"], report_json["atlas"]);
  EXPECT_EQ(fit["diffuse_width"], report_json["atlas"]);

  // The pictures, two rows of the object from three sides: log10 ||CoV|| (all black after one
  // view: one view cannot give a point full rank) and the rank (higher as views complete).
  const Rgba a = read_rgba(out.path / "first.png"), b = read_rgba(out.path / "last.png");
  ASSERT_GT(a.width, 0);
  ASSERT_EQ(a.width, b.width);
  ASSERT_EQ(a.height, b.height);
  const auto [a_cov, a_rank] = halves(a);
  const auto [b_cov, b_rank] = halves(b);
  const Counts ca = count(a_cov), cb = count(b_cov), ra = count(a_rank), rb = count(b_rank);
  const double half = static_cast<double>(a_cov.width) * a_cov.height;
  const int changed_cov = differing(a_cov, b_cov), changed_rank = differing(a_rank, b_rank);
  std::printf(
      "surface picture %dx%d, two rows; after view 1: object %.1f%% of the ||CoV|| row (%.1f%% of it black), %.1f%% of "
      "the "
      "rank row; after view %d: %.1f%% (%.1f%% black), %.1f%%; changed: %.1f%% of the ||CoV|| row, %.1f%% of the rank "
      "row; "
      "full rank on %s of the triangles; the page showed view 1 after %.1f s, all %d after %.1f s\n",
      a.width, a.height, 100 * ca.object / half, 100.0 * ca.black / std::max(ca.object, 1), 100 * ra.object / half,
      kViews, 100 * cb.object / half, 100.0 * cb.black / std::max(cb.object, 1), 100 * rb.object / half,
      100 * changed_cov / half, 100 * changed_rank / half, last["full_rank"].get<std::string>().c_str(),
      std::chrono::duration<double>(t_held - t0).count(), kViews,
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  for (const Counts& k : {ca, cb, ra, rb})
    EXPECT_GT(k.object, half / 10) << "the object covers too little of a row: blank?";
  EXPECT_GT(ca.black, ca.object * 9 / 10) << "after one view every point is below full rank: black";
  EXPECT_LE(cb.black, ca.black);
  EXPECT_GT(ra.coloured, ra.object / 4) << "after one view the seen part has rank 1";
  EXPECT_GT(changed_rank, static_cast<int>(half / 10)) << "the rank picture did not change as views completed";
  EXPECT_TRUE(fs::exists(out.path / "page.png"));
  if (const char* keep = std::getenv("GONIO_DASHBOARD_SHOTS"))  // to look at them
    for (const char* f : {"first.png", "last.png", "page.png"})
      fs::copy_file(out.path / f, fs::path(keep) / f, fs::copy_options::overwrite_existing);
}

}  // namespace
}  // namespace gonio::api::test
