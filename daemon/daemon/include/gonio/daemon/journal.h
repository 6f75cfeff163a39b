#pragma once
// The state directory of goniod and its journal: scans/<id>/scan.toml (the spec as accepted),
// scans/<id>/views/<n>/ (a view's files) and one SQLite database (WAL, synchronous=FULL). A view
// counts only once its row is committed, and its row is committed only after its files are
// written under a temporary name, fsynced and renamed into place: after a crash, a folder
// without a row is debris and a row always has its files.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

struct sqlite3;

namespace gonio::daemon {

// A write that failed (a full disk, a lost mount); the message names the file.
class JournalError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ScanRow {
  std::string id;
  std::string state;                    // see ScanState
  std::string message;                  // why it is in that state (a fault, a refusal), or empty
  std::string spec;                     // the spec's TOML
  double created = 0.0, updated = 0.0;  // seconds since the epoch
};

struct ViewRow {
  int index = 0;          // 0-based
  nlohmann::json record;  // what the view was and what it took (docs/engine.md)
};

// One call that would change something (goniod's audit trail, docs/api.md "Audit"): written
// before the call acts, its outcome after, each in a transaction of its own.
struct AuditEntry {
  std::int64_t id = 0;        // in the order written, from 1
  double time = 0.0;          // seconds since the epoch, when the call came
  std::string who;            // the token's name; "socket (uid N)"; "" where none was given
  std::string role;           // the bearer's role; "" where it has none
  std::string address;        // the caller's IP address; "" over the socket
  std::string method, route;  // "POST", "/v1/scans/{id}/start"
  nlohmann::json params;      // the path's parameters and the body (long text cut short)
  std::optional<int> status;  // the reply's HTTP status; none: the outcome never came
  std::string outcome;        // "ok", or the refusal's "code: message"
  double finished = 0.0;      // when the outcome was written
};

struct AuditQuery {
  double since = 0.0, until = 0.0;  // time bounds (until 0: none)
  std::string route;                // only entries of this route (as the OpenAPI document names it); empty: all
  std::int64_t before = 0;          // entries older than this id (the next page); 0: from the newest
  int limit = 100;
};

// The reply recorded for an Idempotency-Key (journal.h, Journal::idempotency_claim).
struct IdempotentReply {
  std::string request;        // the digest of the call that claimed the key
  std::optional<int> status;  // none: that call has not ended (or goniod stopped before it did)
  std::string body, location;
};

class Journal {
 public:
  // Opens (making them where missing) the state directory and its database. Throws JournalError.
  explicit Journal(std::filesystem::path state_dir);
  ~Journal();
  Journal(const Journal&) = delete;
  Journal& operator=(const Journal&) = delete;

  const std::filesystem::path& state_dir() const { return dir_; }
  std::filesystem::path scan_dir(const std::string& id) const;
  std::filesystem::path view_dir(const std::string& id, int index) const;

  // A new scan (state "created") with its spec written to scans/<id>/scan.toml.
  std::string create_scan(const std::string& spec_text);
  void set_state(const std::string& id, const std::string& state, const std::string& message = {});
  std::optional<ScanRow> scan(const std::string& id) const;
  std::vector<ScanRow> scans() const;
  void remove_scan(const std::string& id);

  std::vector<ViewRow> views(const std::string& id) const;
  // Writes a view's files through `write(folder)` into a temporary folder, fsyncs them and the
  // folder, renames it to view_dir(id, index), then commits the row. Throws JournalError and
  // leaves no row (and no folder under the view's name) where any step fails.
  void commit_view(const std::string& id, int index, const nlohmann::json& record,
                   const std::function<void(const std::filesystem::path&)>& write);
  // Removes view folders and temporaries that have no row (debris of a crash). Returns how many.
  int discard_uncommitted(const std::string& id);

  // The audit trail. audit_begin writes `e` (its id, status and outcome ignored) and returns
  // its id; audit_end writes the outcome. Throws JournalError.
  std::int64_t audit_begin(const AuditEntry& e);
  void audit_end(std::int64_t id, int status, const std::string& outcome);
  // Entries whose outcome never came (goniod stopped between) get `outcome`, status none.
  // Returns how many.
  int audit_interrupted(const std::string& outcome);
  // Removes the entries that came before `before` (seconds since the epoch); returns how many.
  int audit_prune(double before);
  // Newest first.
  std::vector<AuditEntry> audit(const AuditQuery& q) const;

  // Idempotency keys, kept for `window_s` seconds. Claims `key` for the call whose digest is
  // `request` and returns nothing where no live claim had it; else what that claim recorded.
  std::optional<IdempotentReply> idempotency_claim(const std::string& key, const std::string& request, double window_s);
  // The claimed call's reply; or, released, the key is free again (the call failed on goniod's side).
  void idempotency_finish(const std::string& key, int status, const std::string& body, const std::string& location);
  void idempotency_release(const std::string& key);

 private:
  void exec(const std::string& sql) const;
  std::filesystem::path dir_;
  sqlite3* db_ = nullptr;
  mutable std::mutex mutex_;
};

}  // namespace gonio::daemon
