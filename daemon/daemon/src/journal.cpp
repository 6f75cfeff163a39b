#include "gonio/daemon/journal.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>

#include <sqlite3.h>

namespace gonio::daemon {

namespace fs = std::filesystem;

namespace {

double now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

void fsync_path(const fs::path& p, bool directory) {
  const int fd = ::open(p.c_str(), directory ? (O_RDONLY | O_DIRECTORY) : O_RDONLY);
  if (fd < 0 || ::fsync(fd) != 0) {
    if (fd >= 0) ::close(fd);
    throw JournalError("cannot flush '" + p.string() + "' to disk");
  }
  ::close(fd);
}

// One prepared statement, finalised on scope exit.
class Statement {
 public:
  Statement(sqlite3* db, const char* sql) : db_(db) {
    if (sqlite3_prepare_v2(db, sql, -1, &s_, nullptr) != SQLITE_OK)
      throw JournalError(std::string("journal: ") + sqlite3_errmsg(db));
  }
  ~Statement() { sqlite3_finalize(s_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  Statement& bind(int i, const std::string& v) {
    sqlite3_bind_text(s_, i, v.c_str(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Statement& bind(int i, double v) {
    sqlite3_bind_double(s_, i, v);
    return *this;
  }
  Statement& bind(int i, int v) {
    sqlite3_bind_int(s_, i, v);
    return *this;
  }
  Statement& bind(int i, std::int64_t v) {
    sqlite3_bind_int64(s_, i, v);
    return *this;
  }
  bool step() {
    const int rc = sqlite3_step(s_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw JournalError(std::string("journal: ") + sqlite3_errmsg(db_));
  }
  std::string text(int c) const {
    const auto* t = sqlite3_column_text(s_, c);
    return t ? reinterpret_cast<const char*>(t) : "";
  }
  double number(int c) const { return sqlite3_column_double(s_, c); }
  int integer(int c) const { return sqlite3_column_int(s_, c); }
  std::int64_t integer64(int c) const { return sqlite3_column_int64(s_, c); }
  bool null(int c) const { return sqlite3_column_type(s_, c) == SQLITE_NULL; }

 private:
  sqlite3* db_;
  sqlite3_stmt* s_ = nullptr;
};

}  // namespace

Journal::Journal(fs::path state_dir) : dir_(std::move(state_dir)) {
  std::error_code ec;
  fs::create_directories(dir_ / "scans", ec);
  if (ec) throw JournalError("cannot make the state directory '" + (dir_ / "scans").string() + "': " + ec.message());
  const fs::path db = dir_ / "journal.sqlite";
  if (sqlite3_open_v2(db.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX, nullptr) !=
      SQLITE_OK) {
    const std::string why = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    throw JournalError("cannot open the journal '" + db.string() + "': " + why);
  }
  sqlite3_busy_timeout(db_, 5000);
  exec("PRAGMA journal_mode=WAL");
  exec("PRAGMA synchronous=FULL");
  exec(
      "CREATE TABLE IF NOT EXISTS scans (seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT UNIQUE NOT NULL, "
      "state TEXT NOT NULL, message TEXT NOT NULL DEFAULT '', spec TEXT NOT NULL, created REAL, updated REAL)");
  exec(
      "CREATE TABLE IF NOT EXISTS views (scan TEXT NOT NULL, n INTEGER NOT NULL, record TEXT NOT NULL, "
      "committed REAL, PRIMARY KEY (scan, n))");
  exec(
      "CREATE TABLE IF NOT EXISTS audit (id INTEGER PRIMARY KEY AUTOINCREMENT, time REAL NOT NULL, "
      "who TEXT NOT NULL, role TEXT NOT NULL, address TEXT NOT NULL, method TEXT NOT NULL, route TEXT NOT NULL, "
      "params TEXT NOT NULL, status INTEGER, outcome TEXT NOT NULL DEFAULT '', finished REAL)");
  exec("CREATE INDEX IF NOT EXISTS audit_time ON audit (time)");
  exec(
      "CREATE TABLE IF NOT EXISTS idempotency (key TEXT PRIMARY KEY, request TEXT NOT NULL, status INTEGER, "
      "body TEXT NOT NULL DEFAULT '', location TEXT NOT NULL DEFAULT '', created REAL NOT NULL)");
}

Journal::~Journal() {
  sqlite3_close(db_);
}

void Journal::exec(const std::string& sql) const {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string why = err ? err : "unknown error";
    sqlite3_free(err);
    throw JournalError("journal: " + why);
  }
}

fs::path Journal::scan_dir(const std::string& id) const {
  return dir_ / "scans" / id;
}

fs::path Journal::view_dir(const std::string& id, int index) const {
  char name[16];
  std::snprintf(name, sizeof name, "%04d", index);
  return scan_dir(id) / "views" / name;
}

std::string Journal::create_scan(const std::string& spec_text) {
  std::lock_guard lock(mutex_);
  int next = 1;
  {
    // AUTOINCREMENT's counter, not the largest row's: a deleted scan's id is never given again
    // (a client holding it, an event naming it, must not meet another scan under it).
    Statement q(db_, "SELECT COALESCE((SELECT seq FROM sqlite_sequence WHERE name = 'scans'), 0) + 1");
    if (q.step()) next = q.integer(0);
  }
  char id[32];
  std::snprintf(id, sizeof id, "scan-%04d", next);
  const fs::path dir = scan_dir(id);
  std::error_code ec;
  fs::create_directories(dir / "views", ec);
  if (ec) throw JournalError("cannot make '" + (dir / "views").string() + "': " + ec.message());
  {
    std::ofstream out(dir / "scan.toml");
    out << spec_text;
    if (!out) throw JournalError("cannot write '" + (dir / "scan.toml").string() + "'");
  }
  fsync_path(dir / "scan.toml", false);
  const double t = now();
  Statement(db_, "INSERT INTO scans (id, state, spec, created, updated) VALUES (?, 'created', ?, ?, ?)")
      .bind(1, std::string(id))
      .bind(2, spec_text)
      .bind(3, t)
      .bind(4, t)
      .step();
  return id;
}

void Journal::set_state(const std::string& id, const std::string& state, const std::string& message) {
  std::lock_guard lock(mutex_);
  Statement(db_, "UPDATE scans SET state = ?, message = ?, updated = ? WHERE id = ?")
      .bind(1, state)
      .bind(2, message)
      .bind(3, now())
      .bind(4, id)
      .step();
}

std::vector<ScanRow> Journal::scans() const {
  std::lock_guard lock(mutex_);
  Statement q(db_, "SELECT id, state, message, spec, created, updated FROM scans ORDER BY seq");
  std::vector<ScanRow> out;
  while (q.step()) out.push_back({q.text(0), q.text(1), q.text(2), q.text(3), q.number(4), q.number(5)});
  return out;
}

std::optional<ScanRow> Journal::scan(const std::string& id) const {
  for (auto& s : scans())
    if (s.id == id) return s;
  return std::nullopt;
}

void Journal::remove_scan(const std::string& id) {
  {
    std::lock_guard lock(mutex_);
    exec("BEGIN");
    try {
      Statement(db_, "DELETE FROM views WHERE scan = ?").bind(1, id).step();
      Statement(db_, "DELETE FROM scans WHERE id = ?").bind(1, id).step();
      exec("COMMIT");
    } catch (...) {
      exec("ROLLBACK");
      throw;
    }
  }
  std::error_code ec;
  fs::remove_all(scan_dir(id), ec);
}

std::vector<ViewRow> Journal::views(const std::string& id) const {
  std::lock_guard lock(mutex_);
  Statement q(db_, "SELECT n, record FROM views WHERE scan = ? ORDER BY n");
  q.bind(1, id);
  std::vector<ViewRow> out;
  while (q.step()) out.push_back({q.integer(0), nlohmann::json::parse(q.text(1))});
  return out;
}

void Journal::commit_view(const std::string& id, int index, const nlohmann::json& record,
                          const std::function<void(const fs::path&)>& write) {
  const fs::path final_dir = view_dir(id, index);
  const fs::path tmp = final_dir.string() + ".tmp";
  std::error_code ec;
  fs::remove_all(tmp, ec);
  if (!fs::create_directory(tmp, ec) || ec)
    throw JournalError("cannot make '" + tmp.string() + "': " + (ec ? ec.message() : "it exists"));
  try {
    write(tmp);
  } catch (const std::exception& e) {
    fs::remove_all(tmp, ec);
    throw JournalError("writing view " + std::to_string(index) + " failed: " + e.what());
  }
  for (const auto& f : fs::directory_iterator(tmp)) fsync_path(f.path(), false);
  fsync_path(tmp, true);
  fs::remove_all(final_dir, ec);  // debris of an earlier try that never got its row
  fs::rename(tmp, final_dir, ec);
  if (ec) throw JournalError("cannot rename '" + tmp.string() + "': " + ec.message());
  fsync_path(final_dir.parent_path(), true);
  std::lock_guard lock(mutex_);
  try {
    Statement(db_, "INSERT INTO views (scan, n, record, committed) VALUES (?, ?, ?, ?)")
        .bind(1, id)
        .bind(2, index)
        .bind(3, record.dump())
        .bind(4, now())
        .step();
  } catch (const JournalError& e) {  // its files stay, and go at the next run (discard_uncommitted)
    throw JournalError("journalling view " + std::to_string(index) + " failed: " + e.what());
  }
}

int Journal::discard_uncommitted(const std::string& id) {
  const fs::path views_dir = scan_dir(id) / "views";
  std::vector<int> committed;
  for (const auto& v : views(id)) committed.push_back(v.index);
  int removed = 0;
  std::error_code ec;
  if (!fs::is_directory(views_dir, ec)) return 0;
  std::vector<fs::path> debris;
  for (const auto& e : fs::directory_iterator(views_dir)) {
    const std::string name = e.path().filename().string();
    int n = -1;
    const bool numbered = name.size() == 4 && std::sscanf(name.c_str(), "%d", &n) == 1;
    if (!numbered || std::find(committed.begin(), committed.end(), n) == committed.end()) debris.push_back(e.path());
  }
  for (const auto& p : debris) removed += fs::remove_all(p, ec) > 0;
  return removed;
}

std::int64_t Journal::audit_begin(const AuditEntry& e) {
  std::lock_guard lock(mutex_);
  Statement(db_, "INSERT INTO audit (time, who, role, address, method, route, params) VALUES (?, ?, ?, ?, ?, ?, ?)")
      .bind(1, e.time > 0 ? e.time : now())
      .bind(2, e.who)
      .bind(3, e.role)
      .bind(4, e.address)
      .bind(5, e.method)
      .bind(6, e.route)
      .bind(7, e.params.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace))
      .step();
  return sqlite3_last_insert_rowid(db_);
}

void Journal::audit_end(std::int64_t id, int status, const std::string& outcome) {
  std::lock_guard lock(mutex_);
  Statement(db_, "UPDATE audit SET status = ?, outcome = ?, finished = ? WHERE id = ?")
      .bind(1, status)
      .bind(2, outcome)
      .bind(3, now())
      .bind(4, id)
      .step();
}

int Journal::audit_interrupted(const std::string& outcome) {
  std::lock_guard lock(mutex_);
  Statement(db_, "UPDATE audit SET outcome = ?, finished = ? WHERE status IS NULL AND outcome = ''")
      .bind(1, outcome)
      .bind(2, now())
      .step();
  return sqlite3_changes(db_);
}

int Journal::audit_prune(double before) {
  std::lock_guard lock(mutex_);
  Statement(db_, "DELETE FROM audit WHERE time < ?").bind(1, before).step();
  return sqlite3_changes(db_);
}

std::vector<AuditEntry> Journal::audit(const AuditQuery& q) const {
  std::lock_guard lock(mutex_);
  Statement s(db_,
              "SELECT id, time, who, role, address, method, route, params, status, outcome, finished FROM audit "
              "WHERE time >= ? AND (? = 0 OR time < ?) AND (? = '' OR route = ?) AND (? = 0 OR id < ?) "
              "ORDER BY id DESC LIMIT ?");
  s.bind(1, q.since).bind(2, q.until).bind(3, q.until).bind(4, q.route).bind(5, q.route);
  s.bind(6, q.before).bind(7, q.before).bind(8, q.limit);
  std::vector<AuditEntry> out;
  while (s.step()) {
    AuditEntry e;
    e.id = s.integer64(0);
    e.time = s.number(1);
    e.who = s.text(2);
    e.role = s.text(3);
    e.address = s.text(4);
    e.method = s.text(5);
    e.route = s.text(6);
    e.params = nlohmann::json::parse(s.text(7), nullptr, false);
    if (!s.null(8)) e.status = s.integer(8);
    e.outcome = s.text(9);
    e.finished = s.number(10);
    out.push_back(std::move(e));
  }
  return out;
}

std::optional<IdempotentReply> Journal::idempotency_claim(const std::string& key, const std::string& request,
                                                          double window_s) {
  std::lock_guard lock(mutex_);
  exec("BEGIN IMMEDIATE");
  try {
    const double t = now();
    Statement(db_, "DELETE FROM idempotency WHERE created < ?").bind(1, t - window_s).step();
    Statement q(db_, "SELECT request, status, body, location FROM idempotency WHERE key = ?");
    q.bind(1, key);
    std::optional<IdempotentReply> found;
    if (q.step()) {
      found = IdempotentReply{q.text(0), std::nullopt, q.text(2), q.text(3)};
      if (!q.null(1)) found->status = q.integer(1);
    } else {
      Statement(db_, "INSERT INTO idempotency (key, request, created) VALUES (?, ?, ?)")
          .bind(1, key)
          .bind(2, request)
          .bind(3, t)
          .step();
    }
    exec("COMMIT");
    return found;
  } catch (...) {
    exec("ROLLBACK");
    throw;
  }
}

void Journal::idempotency_finish(const std::string& key, int status, const std::string& body,
                                 const std::string& location) {
  std::lock_guard lock(mutex_);
  Statement(db_, "UPDATE idempotency SET status = ?, body = ?, location = ? WHERE key = ?")
      .bind(1, status)
      .bind(2, body)
      .bind(3, location)
      .bind(4, key)
      .step();
}

void Journal::idempotency_release(const std::string& key) {
  std::lock_guard lock(mutex_);
  Statement(db_, "DELETE FROM idempotency WHERE key = ?").bind(1, key).step();
}

}  // namespace gonio::daemon
