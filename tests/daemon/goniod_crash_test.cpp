// goniod as a process: killed with SIGKILL at seeded random moments of a simulated scan and
// started again, it completes the scan with exactly the planned views.
//   A: the scan uninterrupted, the reference.
//   B: the same scan, goniod SIGKILLed at seeded random moments (one kill in five as a view
//      folder is renamed into place) and started again with --once until it ends by itself.
//   C: SIGTERM midway leaves the scan queued with its views; --once completes it.
// B and C must journal A's views (index, camera, light, joints, gain, metrics), each with its
// files, and leave no debris.
//
// Soak, 100 kills instead of 20 (GONIO_SOAK_KILLS sets how many land on a running goniod):
//   tests/soak/crash-soak.sh [BUILD_DIR]
// which runs
//   GONIO_SOAK_KILLS=100 BUILD_DIR/tests/goniod_tests --gtest_filter=GoniodCrash.SigkillAtRandomMoments*
// The state directories and goniod's logs (and B-kills.tsv, where each kill landed) stay in
// $TMPDIR/goniod-crash-XXXXXX when a test fails, or with GONIO_TEST_KEEP=1.

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/inotify.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <nlohmann/json.hpp>

extern char** environ;

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

constexpr int kViews = 8;        // the spec's [budget] views
constexpr int kMaxStarts = 200;  // goniod starts per test, kills included
const std::string kTimeScale = "20";
// Without the planner's feedback: a view killed mid-capture is photographed again, with other
// sensor noise, and a fit of other pixels may plan other views. The journal's claim tested here
// is about plans, not noise (the engine's test resumes with the same frames, feedback on).
const std::string kSpec = R"(name = "crash test"
[object]
mesh = "torus"
radius_mm = 120
[planner]
seed = 7
atlas = 48
sphere_points = 24
refine_evaluations = 20
feedback = false
[budget]
views = 8
)";  // kViews

double wall_now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

void pause_for(double seconds) {
  if (!(seconds > 0)) return;
  timespec t{static_cast<time_t>(seconds), static_cast<long>((seconds - std::floor(seconds)) * 1e9)};
  while (nanosleep(&t, &t) != 0 && errno == EINTR) {
  }
}

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

std::string tail(const std::string& s, std::size_t n = 3000) {
  return s.size() <= n ? s : "..." + s.substr(s.size() - n);
}

std::string describe(int status) {
  if (WIFEXITED(status)) return "exit " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return "killed by signal " + std::to_string(WTERMSIG(status));
  return "wait status " + std::to_string(status);
}

bool exited_with(const std::optional<int>& status, int code) {
  return status && WIFEXITED(*status) && WEXITSTATUS(*status) == code;
}

// How many SIGKILLs the crash test lands on a running goniod: GONIO_SOAK_KILLS, default 20.
int soak_kills() {
  const char* v = std::getenv("GONIO_SOAK_KILLS");
  if (!v || !*v) return 20;
  char* end = nullptr;
  const long n = std::strtol(v, &end, 10);
  if (*end != '\0' || n < 0 || n > kMaxStarts - 1) {
    ADD_FAILURE() << "GONIO_SOAK_KILLS must be a number of kills in [0, " << kMaxStarts - 1 << "], not '" << v << "'";
    return 20;
  }
  return static_cast<int>(n);
}

// One goniod process (no shell), stdout and stderr in files. Killed and reaped if still running
// when destroyed.
class Goniod {
 public:
  Goniod(const std::vector<std::string>& args, const fs::path& log_stem)
      : out_(log_stem.string() + ".out"), err_(log_stem.string() + ".err") {
    std::vector<std::string> all{GONIOD_BINARY};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t files;
    posix_spawn_file_actions_init(&files);
    posix_spawn_file_actions_addopen(&files, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_addopen(&files, STDOUT_FILENO, out_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_addopen(&files, STDERR_FILENO, err_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawnattr_t attr;
    posix_spawnattr_init(&attr);
    sigset_t none, defaults;
    sigemptyset(&none);
    sigemptyset(&defaults);
    for (int s : {SIGINT, SIGTERM, SIGUSR1, SIGPIPE}) sigaddset(&defaults, s);
    posix_spawnattr_setsigmask(&attr, &none);
    posix_spawnattr_setsigdefault(&attr, &defaults);
    posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
    started_wall_ = wall_now();
    started_ = Clock::now();
    spawn_error_ = posix_spawn(&pid_, GONIOD_BINARY, &files, &attr, argv.data(), environ);
    if (spawn_error_ != 0) pid_ = -1;
    posix_spawnattr_destroy(&attr);
    posix_spawn_file_actions_destroy(&files);
  }
  ~Goniod() {
    if (pid_ > 0 && !status_) {
      ::kill(pid_, SIGKILL);
      int s = 0;
      while (waitpid(pid_, &s, 0) < 0 && errno == EINTR) {
      }
    }
  }
  Goniod(const Goniod&) = delete;
  Goniod& operator=(const Goniod&) = delete;

  bool started() const { return pid_ > 0; }
  std::string spawn_error() const { return std::strerror(spawn_error_); }
  double started_wall() const { return started_wall_; }  // seconds since the epoch, as the journal's times
  Clock::time_point started_at() const { return started_; }
  void signal(int sig) const {
    if (pid_ > 0 && !status_) ::kill(pid_, sig);
  }
  // Its wait status once it has ended, waiting for that until `deadline`; nullopt while it runs.
  std::optional<int> wait_until(Clock::time_point deadline) {
    while (pid_ > 0 && !status_) {
      int s = 0;
      const pid_t r = waitpid(pid_, &s, WNOHANG);
      if (r == pid_) {
        status_ = s;
      } else if (r < 0 && errno != EINTR) {
        ADD_FAILURE() << "waitpid: " << std::strerror(errno);
        return std::nullopt;
      } else if (Clock::now() >= deadline) {
        return std::nullopt;
      } else {
        pause_for(0.002);  // polling a child process for its end, with a deadline
      }
    }
    return status_;
  }
  std::optional<int> wait_for(double seconds) {
    return wait_until(Clock::now() + std::chrono::microseconds(static_cast<long>(seconds * 1e6)));
  }
  bool running() { return !wait_until(Clock::now()); }
  std::string out() const { return read_file(out_); }
  std::string err() const { return read_file(err_); }
  std::string logs() const {
    return "stdout " + out_.string() + ":\n" + tail(out()) + "\nstderr " + err_.string() + ":\n" + tail(err());
  }

 private:
  fs::path out_, err_;
  pid_t pid_ = -1;
  int spawn_error_ = 0;
  std::optional<int> status_;
  double started_wall_ = 0.0;
  Clock::time_point started_;
};

struct ViewRow {
  int n = 0;
  json record;
  double committed = 0.0;  // seconds since the epoch
};

struct ScanRow {
  std::string id, state, message;
};

// The journal of a state directory (STATE_DIR/journal.sqlite), read only, as another process
// sees it. While goniod runs, open one only once its -wal file exists (wait_for_journal), so that
// a reader never keeps goniod from switching the journal to WAL.
class JournalReader {
 public:
  explicit JournalReader(const fs::path& state_dir) {
    const fs::path db = state_dir / "journal.sqlite";
    std::error_code ec;
    if (!fs::exists(db.string() + "-wal", ec) && !fs::exists(db, ec)) return;
    if (sqlite3_open_v2(db.c_str(), &db_, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
      error_ = db_ ? sqlite3_errmsg(db_) : "cannot open";
      sqlite3_close(db_);
      db_ = nullptr;
      return;
    }
    sqlite3_busy_timeout(db_, 2000);
  }
  ~JournalReader() { sqlite3_close(db_); }
  JournalReader(const JournalReader&) = delete;
  JournalReader& operator=(const JournalReader&) = delete;

  const std::string& error() const { return error_; }
  std::optional<std::vector<ScanRow>> scans() {
    std::vector<ScanRow> out;
    if (!query("SELECT id, state, message FROM scans ORDER BY seq", {}, [&](sqlite3_stmt* s) {
          out.push_back({text(s, 0), text(s, 1), text(s, 2)});
        }))
      return std::nullopt;
    return out;
  }
  std::optional<std::vector<ViewRow>> views(const std::string& scan) {
    std::vector<ViewRow> out;
    bool parsed = true;
    if (!query("SELECT n, record, committed FROM views WHERE scan = ? ORDER BY n", scan, [&](sqlite3_stmt* s) {
          ViewRow r;
          r.n = sqlite3_column_int(s, 0);
          r.record = json::parse(text(s, 1), nullptr, false);
          r.committed = sqlite3_column_double(s, 2);
          parsed = parsed && !r.record.is_discarded();
          out.push_back(std::move(r));
        }))
      return std::nullopt;
    if (!parsed) {
      error_ = "a view's record is not JSON";
      return std::nullopt;
    }
    return out;
  }

 private:
  static std::string text(sqlite3_stmt* s, int c) {
    const auto* t = sqlite3_column_text(s, c);
    return t ? reinterpret_cast<const char*>(t) : "";
  }
  template <class Row>
  bool query(const char* sql, const std::optional<std::string>& arg, Row row) {
    if (!db_) {
      if (error_.empty()) error_ = "no journal";
      return false;
    }
    sqlite3_stmt* s = nullptr;
    if (sqlite3_prepare_v2(db_, sql, -1, &s, nullptr) != SQLITE_OK) {
      error_ = sqlite3_errmsg(db_);
      sqlite3_finalize(s);
      return false;
    }
    if (arg) sqlite3_bind_text(s, 1, arg->c_str(), static_cast<int>(arg->size()), SQLITE_TRANSIENT);
    int rc;
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) row(s);
    if (rc != SQLITE_DONE) error_ = sqlite3_errmsg(db_);
    sqlite3_finalize(s);
    return rc == SQLITE_DONE;
  }
  sqlite3* db_ = nullptr;
  std::string error_;
};

// Polls (a child process's progress, bounded by `seconds`) until `ready` says yes; false if
// goniod ends or time runs out first.
template <class Ready>
bool wait_for_journal(Goniod& g, const fs::path& state_dir, double seconds, Ready ready) {
  const auto deadline = Clock::now() + std::chrono::microseconds(static_cast<long>(seconds * 1e6));
  while (Clock::now() < deadline) {
    if (!g.running()) return false;
    std::error_code ec;
    if (fs::exists(state_dir / "journal.sqlite-wal", ec)) {
      JournalReader j(state_dir);
      if (auto scans = j.scans(); scans && scans->size() == 1 && ready(j, scans->front())) return true;
    }
    pause_for(0.002);
  }
  return false;
}

std::set<std::string> entries(const fs::path& dir) {
  std::set<std::string> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) out.insert(e.path().filename().string());
  return out;
}

std::string view_name(int n) {
  char b[16];
  std::snprintf(b, sizeof b, "%04d", n);
  return b;
}

double mtime(const fs::path& p) {
  struct stat st {};
  if (::stat(p.c_str(), &st) != 0) return 0.0;
  return static_cast<double>(st.st_mtim.tv_sec) + 1e-9 * static_cast<double>(st.st_mtim.tv_nsec);
}

// Run A: the scan uninterrupted, and what its timing says about where a kill lands.
struct Reference {
  std::vector<ViewRow> views;
  std::set<std::string> files;  // in each view folder
  double first_s = 0.0;         // from goniod's start to its first view committed
  double view_s = 0.0;          // between commits after that
  double home_s = 0.0;          // from the start to the gantry homed (an estimate)
  double wait0_s = 0.0;         // the first view's wait for its plan, move and capture
  double move0_s = 0.0, capture0_s = 0.0;
};

// The deterministic fields of view `n` of a scan are those of the reference's.
void expect_same_view(const json& ref, const json& got, int n) {
  EXPECT_EQ(got.at("index"), ref.at("index")) << "view " << n;
  for (const char* key : {"camera", "light", "joints_deg"}) {
    ASSERT_EQ(got.at(key).size(), ref.at(key).size()) << "view " << n << " " << key;
    double off = 0.0;
    for (std::size_t c = 0; c < ref.at(key).size(); ++c)
      off = std::max(off, std::abs(got.at(key).at(c).get<double>() - ref.at(key).at(c).get<double>()));
    EXPECT_LE(off, 1e-9) << "view " << n << " " << key << ": the resumed scan planned another view\n  reference "
                         << ref.at(key).dump() << "\n  this scan " << got.at(key).dump();
  }
  const double gain = ref.at("gain").get<double>();
  EXPECT_NEAR(got.at("gain").get<double>(), gain, 1e-9 * std::abs(gain)) << "view " << n << " gain";
  EXPECT_EQ(got.at("metrics"), ref.at("metrics"))
      << "view " << n << " metrics:\n  reference " << ref.at("metrics").dump() << "\n  this scan "
      << got.at("metrics").dump();
}

// The scan's views are views 0 ... rows-1 of the reference, each with its folder and files (the
// folder's view.json its row's record), and views/ holds nothing else.
void expect_views_like_reference(const fs::path& state_dir, const std::string& id, const std::vector<ViewRow>& rows,
                                 const Reference& ref) {
  ASSERT_LE(rows.size(), ref.views.size());
  std::set<std::string> folders;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const int n = static_cast<int>(i);
    ASSERT_EQ(rows[i].n, n) << "the journal's views are not 0, 1, ...";
    expect_same_view(ref.views[i].record, rows[i].record, n);
    folders.insert(view_name(n));
    const fs::path dir = state_dir / "scans" / id / "views" / view_name(n);
    EXPECT_EQ(entries(dir), ref.files) << dir << ": a committed view without its files";
    for (const auto& f : ref.files) {
      std::error_code ec;
      EXPECT_GT(fs::file_size(dir / f, ec), 0u) << dir / f;
    }
    const json meta = json::parse(read_file(dir / "view.json"), nullptr, false);
    EXPECT_EQ(meta, rows[i].record) << dir / "view.json"
                                    << " is not the record of its journal row";
  }
  EXPECT_EQ(entries(state_dir / "scans" / id / "views"), folders)
      << "scans/" << id << "/views/ holds folders (or .tmp) without a row";
}

// The one scan of `state_dir` completed with the reference's views.
void expect_completed_like_reference(const fs::path& state_dir, const Reference& ref) {
  JournalReader j(state_dir);
  const auto scans = j.scans();
  ASSERT_TRUE(scans) << j.error();
  ASSERT_EQ(scans->size(), 1u);
  const ScanRow& s = scans->front();
  EXPECT_EQ(s.state, "completed") << s.message;
  const auto rows = j.views(s.id);
  ASSERT_TRUE(rows) << j.error();
  ASSERT_EQ(rows->size(), static_cast<std::size_t>(kViews));
  expect_views_like_reference(state_dir, s.id, *rows, ref);
}

class GoniodCrash : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    std::string stem = (fs::temp_directory_path() / "goniod-crash-XXXXXX").string();
    if (!mkdtemp(stem.data())) {
      failure_ = "cannot make a temporary folder: " + std::string(std::strerror(errno));
      return;
    }
    root_ = stem;
    fs::create_directories(root_ / "logs");
    std::ofstream(spec_path()) << kSpec;

    const fs::path a = root_ / "A";
    Goniod g(args(a, {"--run", spec_path().string()}), root_ / "logs" / "A");
    if (!g.started()) {
      failure_ = "cannot start " + std::string(GONIOD_BINARY) + ": " + g.spawn_error();
      return;
    }
    const auto status = g.wait_for(120);
    if (!exited_with(status, 0)) {
      const std::string err = g.err();
      if (err.find("no headless OpenGL") != std::string::npos) {
        skip_ = "the simulated camera needs headless OpenGL: " + tail(err, 500);
      } else {
        failure_ = "run A: " + (status ? describe(*status) : std::string("did not end in 120 s")) + "\n" + g.logs();
      }
      return;
    }
    JournalReader j(a);
    const auto scans = j.scans();
    const auto rows = scans && scans->size() == 1 ? j.views(scans->front().id) : std::nullopt;
    if (!rows || rows->size() != static_cast<std::size_t>(kViews) || scans->front().state != "completed") {
      failure_ = "run A did not journal a completed scan of " + std::to_string(kViews) + " views: " + j.error();
      return;
    }
    Reference& r = reference_;
    r.views = *rows;
    r.files = entries(a / "scans" / scans->front().id / "views" / view_name(0));
    const auto& v0 = r.views.front().record;
    r.first_s = r.views.front().committed - g.started_wall();
    r.view_s = (r.views.back().committed - r.views.front().committed) / (kViews - 1);
    r.wait0_s = v0.at("wait_s").get<double>();
    r.move0_s = v0.at("move_s").get<double>();
    r.capture0_s = v0.at("capture_s").get<double>();
    // The first view photographed: when its first file, radiance.exr, was written (less its encoding).
    const fs::path exr = a / "scans" / scans->front().id / "views" / view_name(0) / "radiance.exr";
    const double photographed = mtime(exr) - g.started_wall();
    r.home_s = std::max(0.0, photographed - r.wait0_s - r.move0_s - r.capture0_s);
    std::cout << "run A: homed at about " << r.home_s << " s, first view photographed at " << photographed
              << " s, committed at " << r.first_s << " s, then one every " << r.view_s << " s\n";
  }

  static void TearDownTestSuite() {
    if (root_.empty()) return;
    const char* keep = std::getenv("GONIO_TEST_KEEP");
    if (::testing::UnitTest::GetInstance()->failed_test_count() == 0 && !(keep && *keep)) {
      std::error_code ec;
      fs::remove_all(root_, ec);
    } else {
      std::cout << "kept the state directories and logs in " << root_ << "\n";
    }
  }

  void SetUp() override {
    if (!skip_.empty()) GTEST_SKIP() << skip_;
    ASSERT_TRUE(failure_.empty()) << failure_;
    // Checked here too: the reference must hold every file a view is documented to have.
    for (const char* f : {"radiance.exr", "view.json", "lit_0.png", "dark_0.png"})
      ASSERT_TRUE(reference_.files.count(f)) << "run A's view folders lack " << f;
  }

  static fs::path spec_path() { return root_ / "scan.toml"; }
  static std::vector<std::string> args(const fs::path& state_dir, std::vector<std::string> more) {
    std::vector<std::string> a{"--sim",       "--state-dir", state_dir.string(), "--time-scale", kTimeScale,
                               "--log-level", "info"};
    a.insert(a.end(), more.begin(), more.end());
    return a;
  }

  static inline fs::path root_;
  static inline std::string skip_, failure_;
  static inline Reference reference_;
};

// When each goniod is killed. Most kills come u * (first + extra) after its start, u seeded
// uniform on [0, 1), `first` when run A committed its first view; `extra` is steered by how far
// the scan has got, so that it advances evenly over the kills, reaching kViews - 2 views at the
// last: with two views left every kill lands before the first view is photographed (no view
// can be committed), so no kill is lost to a scan that completed by itself. One kill in five
// (seeded) comes instead as a view's folder is renamed into place, in the few milliseconds
// before its row is committed, which a random moment seldom hits.
class KillSchedule {
 public:
  struct Kill {
    double delay = 0.0;      // seconds after the start
    bool at_rename = false;  // or at the first rename of a view folder
  };
  KillSchedule(int kills, const Reference& r, std::uint64_t seed) : kills_(kills), r_(r), rng_(seed) {}
  Kill next(int committed, int kills_done) {
    const double u = unit(), v = unit();
    const int left = kViews - committed;
    if (left <= 2) return {u * 0.6 * (r_.home_s + r_.wait0_s + r_.move0_s), false};
    const double on_track = static_cast<double>(kViews - 2) * kills_done / kills_;
    const double extra =
        std::clamp(r_.view_s * (1.0 + on_track - committed), -0.3 * r_.first_s, (left - 2.5) * r_.view_s);
    return {u * (r_.first_s + extra), v < 0.2};
  }

 private:
  double unit() { return static_cast<double>(rng_() >> 11) * 0x1.0p-53; }
  int kills_;
  const Reference& r_;
  std::mt19937_64 rng_;
};

// Watches a scan's views/ folder for a view folder renamed into place (its .tmp becoming it).
class RenameWatch {
 public:
  explicit RenameWatch(const fs::path& views_dir) : fd_(inotify_init1(IN_CLOEXEC | IN_NONBLOCK)) {
    if (fd_ >= 0 && inotify_add_watch(fd_, views_dir.c_str(), IN_MOVED_TO) < 0) {
      ::close(fd_);
      fd_ = -1;
    }
  }
  ~RenameWatch() {
    if (fd_ >= 0) ::close(fd_);
  }
  RenameWatch(const RenameWatch&) = delete;
  RenameWatch& operator=(const RenameWatch&) = delete;
  bool ok() const { return fd_ >= 0; }
  // Drops the renames seen so far.
  void clear() {
    alignas(inotify_event) char buf[4096];
    while (::read(fd_, buf, sizeof buf) > 0) {
    }
  }
  // Waits, while `g` runs and at most `seconds`, for the next rename; true once one came.
  bool wait(Goniod& g, double seconds) {
    const auto deadline = Clock::now() + std::chrono::microseconds(static_cast<long>(seconds * 1e6));
    alignas(inotify_event) char buf[4096];
    while (Clock::now() < deadline && g.running()) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 50) <= 0) continue;
      const ssize_t n = ::read(fd_, buf, sizeof buf);
      for (ssize_t at = 0; at < n;) {
        const auto* e = reinterpret_cast<const inotify_event*>(buf + at);
        const std::string name = e->len ? e->name : "";
        if ((e->mask & IN_MOVED_TO) && name.size() == 4) return true;
        at += static_cast<ssize_t>(sizeof(inotify_event) + e->len);
      }
    }
    return false;
  }

 private:
  int fd_;
};

// What a kill left on disk: a .tmp folder (the view's files being written and flushed), a view
// folder without its row (renamed, the row not yet committed), or neither.
std::string disk_phase(const std::set<std::string>& in_views, const std::vector<ViewRow>& rows) {
  for (const auto& name : in_views)
    if (name.size() > 4 && name.substr(name.size() - 4) == ".tmp") return "writing files (a .tmp folder)";
  std::set<std::string> rowless = in_views;
  for (const auto& v : rows) rowless.erase(view_name(v.n));
  if (!rowless.empty()) return "committing (a folder without its row)";
  return "no debris";
}

// What the gantry was doing at the kill (`kill_wall`, seconds since the epoch) of a run started
// at `started_wall` with `first_of_run` views committed: an estimate. From the last view this
// run photographed (its radiance.exr, the first file written once a view is photographed, in
// its folder or its .tmp), or else from the start and run A's homing, the views that follow
// each wait for their plan, move and capture as long as they did in run A (a run's first view
// as long as run A's first).
std::string gantry_phase(double kill_wall, double started_wall, const fs::path& views_dir, int first_of_run,
                         const Reference& r) {
  int j = first_of_run;
  double t = started_wall + r.home_s;
  for (const auto& name : entries(views_dir)) {
    const double photographed = mtime(views_dir / name / "radiance.exr");
    const int n = std::atoi(name.c_str());
    if (photographed >= started_wall && n + 1 > j) {
      j = n + 1;
      t = photographed;
    }
  }
  if (j == first_of_run && kill_wall < t) return "startup or homing";
  for (; j < kViews; ++j) {
    const json& d = (j == first_of_run ? r.views.front() : r.views[j]).record;
    for (const auto& [key, phase] :
         {std::pair{"wait_s", "planning"}, {"move_s", "moving"}, {"capture_s", "capturing"}}) {
      t += d.at(key).get<double>();
      if (kill_wall < t) return std::string(phase) + (j == first_of_run ? " (a run's first view)" : "");
    }
  }
  return "done (the last views being written)";
}

TEST_F(GoniodCrash, SigkillAtRandomMomentsThenOnceCompletesTheSameViews) {
  const int kills_wanted = soak_kills();
  const Reference& ref = reference_;
  const fs::path dir = root_ / "B", logs = root_ / "logs";
  const auto started = Clock::now();
  const auto deadline = started + std::chrono::seconds(60 + 4 * kills_wanted);
  KillSchedule schedule(kills_wanted, ref, 0x676f6e696f64ull);  // a fixed seed: the same random draws every run

  int kills = 0, committed = 0, at_rename = 0;
  std::unique_ptr<RenameWatch> watch;
  std::string id;
  std::map<std::string, int> on_disk, gantry;  // kills by what they left on disk, by the gantry's phase
  std::map<int, int> resumed_at;               // runs that started with that many views committed
  std::ofstream table(logs / "B-kills.tsv");
  table << "start\tkill\tdelay_s\tcommitted_before\tcommitted_after\ton_disk\tgantry (estimated)\n";
  bool ended = false, expect_discard = false;
  for (int start = 0; start < kMaxStarts && !ended; ++start) {
    ASSERT_LT(Clock::now(), deadline) << "the scan did not end within the test's deadline after " << kills << " kills";
    const std::vector<std::string> how_to_start =
        start == 0 ? std::vector<std::string>{"--run", spec_path().string()} : std::vector<std::string>{"--once"};
    Goniod g(args(dir, how_to_start), logs / ("B-" + view_name(start)));
    ASSERT_TRUE(g.started()) << g.spawn_error();
    auto t0 = g.started_at();
    if (start == 0) {
      // A kill before the scan is queued would leave no scan to resume: the delays count from there.
      auto queued = [&](JournalReader&, const ScanRow& s) {
        id = s.id;
        return s.state == "queued" || s.state == "running";
      };
      ASSERT_TRUE(wait_for_journal(g, dir, 30, queued)) << "the scan of --run was never queued\n" << g.logs();
      t0 = Clock::now();
      watch = std::make_unique<RenameWatch>(dir / "scans" / id / "views");
    }
    ++resumed_at[committed];
    double delay = -1.0, kill_wall = 0.0;
    std::string how = "none";
    if (kills < kills_wanted) {
      const KillSchedule::Kill k = schedule.next(committed, kills);
      if (k.at_rename) {
        ASSERT_TRUE(watch && watch->ok()) << "cannot watch the views folder (inotify)";
        watch->clear();
        ASSERT_TRUE(watch->wait(g, 30)) << "start " << start << ": no view folder was renamed into place\n" << g.logs();
        delay = seconds_since(t0);
        how = "at a rename";
        ++at_rename;
      } else {
        delay = k.delay;
        how = "random";
        pause_for(delay - seconds_since(t0));  // the random moment of the kill
      }
      kill_wall = wall_now();
      g.signal(SIGKILL);
    }
    const auto status = g.wait_until(std::min(deadline, Clock::now() + std::chrono::seconds(60)));
    ASSERT_TRUE(status) << "goniod (start " << start << ") did not end: a hang\n" << g.logs();
    if (expect_discard) {  // the debris of a kill goes before the gantry is homed
      const std::string err = g.err();
      if (err.find("discarded") != std::string::npos) {
        expect_discard = false;
      } else if (err.find("homing the gantry") != std::string::npos) {
        ADD_FAILURE() << "start " << start << " follows a kill that left debris, but did not discard it\n" << g.logs();
        expect_discard = false;
      }
    }
    if (!(WIFSIGNALED(*status) && WTERMSIG(*status) == SIGKILL)) {
      ASSERT_TRUE(exited_with(status, 0)) << "start " << start << ": " << describe(*status) << "\n" << g.logs();
      ended = true;  // it exited by itself: idle, the scan no longer queued or running
      table << start << "\t" << how << "\t" << delay << "\t" << committed << "\t-\tended by itself\n";
      break;
    }
    ++kills;
    // What the kill left: every committed row still has its files; its debris is named.
    const fs::path views_dir = dir / "scans" / id / "views";
    const auto in_views = entries(views_dir);
    JournalReader j(dir);
    const auto rows = j.views(id);
    ASSERT_TRUE(rows) << "after kill " << kills << ": " << j.error();
    ASSERT_GE(static_cast<int>(rows->size()), committed) << "after kill " << kills << ": committed views vanished";
    const std::string disk = disk_phase(in_views, *rows);
    const std::string moving = gantry_phase(kill_wall, g.started_wall(), views_dir, committed, ref);
    ++on_disk[disk];
    ++gantry[moving];
    expect_discard = expect_discard || disk != "no debris";
    table << start << "\t" << how << "\t" << delay << "\t" << committed << "\t" << rows->size() << "\t" << disk << "\t"
          << moving << "\n";
    std::set<std::string> rowless = in_views;
    for (std::size_t i = 0; i < rows->size(); ++i) {
      const ViewRow& v = (*rows)[i];
      ASSERT_EQ(v.n, static_cast<int>(i)) << "after kill " << kills;
      expect_same_view(ref.views[i].record, v.record, v.n);
      const fs::path vd = views_dir / view_name(v.n);
      EXPECT_EQ(entries(vd), ref.files) << "after kill " << kills << ": " << vd << " is a row without its files";
      rowless.erase(view_name(v.n));
    }
    EXPECT_LE(rowless.size(), 1u) << "after kill " << kills << ": more debris than the view being written";
    committed = static_cast<int>(rows->size());
    if (HasFailure()) return;
  }
  ASSERT_TRUE(ended) << "goniod was still being restarted after " << kMaxStarts << " starts";
  const double wall = seconds_since(started);

  std::ostringstream report;
  report << kills << " kills (" << at_rename << " at a view folder's rename) in " << wall
         << " s; what they left on disk:";
  for (const auto& [phase, n] : on_disk) report << "\n  " << n << "\t" << phase;
  report << "\nwhat the gantry was doing (estimated from run A's durations):";
  for (const auto& [phase, n] : gantry) report << "\n  " << n << "\t" << phase;
  report << "\nruns that started with k views committed (k: runs):";
  for (const auto& [k, n] : resumed_at) report << " " << k << ":" << n;
  std::cout << report.str() << "\n(table in " << (logs / "B-kills.tsv").string() << ")\n";
  RecordProperty("kills", kills);

  EXPECT_GE(kills, kills_wanted) << "the scan completed before every kill landed";
  EXPECT_GE(resumed_at.size(), 3u) << "every kill landed at the same few views: " << report.str();
  expect_completed_like_reference(dir, ref);
}

TEST_F(GoniodCrash, SigtermLeavesTheScanQueuedAndOnceCompletesIt) {
  const Reference& ref = reference_;
  const fs::path dir = root_ / "C", logs = root_ / "logs";
  std::string id;
  int before = 0;
  {
    Goniod g(args(dir, {"--run", spec_path().string()}), logs / "C-run");
    ASSERT_TRUE(g.started()) << g.spawn_error();
    auto two_views = [&](JournalReader& j, const ScanRow& s) {
      id = s.id;
      const auto rows = j.views(s.id);
      return rows && rows->size() >= 2;
    };
    ASSERT_TRUE(wait_for_journal(g, dir, 60, two_views)) << "two views were never committed\n" << g.logs();
    g.signal(SIGTERM);
    const auto status = g.wait_for(30);
    ASSERT_TRUE(status) << "goniod did not stop after SIGTERM\n" << g.logs();
    EXPECT_TRUE(exited_with(status, 1)) << describe(*status) << " (1: the scan did not complete)\n" << g.logs();

    JournalReader j(dir);
    const auto scans = j.scans();
    ASSERT_TRUE(scans && scans->size() == 1) << j.error();
    EXPECT_EQ(scans->front().state, "queued") << scans->front().message;
    EXPECT_EQ(scans->front().message, "goniod stopped");
    const auto rows = j.views(id);
    ASSERT_TRUE(rows) << j.error();
    before = static_cast<int>(rows->size());
    ASSERT_GE(before, 2);
    ASSERT_LT(before, kViews) << "SIGTERM came too late to stop the scan midway";
    // A graceful stop finishes the view in flight: nothing to discard.
    expect_views_like_reference(dir, id, *rows, ref);
    EXPECT_NE(g.out().find("queued after " + std::to_string(before) + " views"), std::string::npos) << g.logs();
  }
  Goniod h(args(dir, {"--once"}), logs / "C-once");
  ASSERT_TRUE(h.started()) << h.spawn_error();
  const auto status = h.wait_for(60);
  ASSERT_TRUE(exited_with(status, 0)) << (status ? describe(*status) : "did not end in 60 s") << "\n" << h.logs();
  EXPECT_NE(h.err().find("was queued when goniod stopped: resuming it"), std::string::npos) << h.logs();
  EXPECT_EQ(h.err().find("discarded"), std::string::npos) << h.logs();
  expect_completed_like_reference(dir, ref);
  std::cout << "SIGTERM after " << before << " views; --once completed the scan\n";
}

}  // namespace
