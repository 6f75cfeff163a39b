#pragma once
// The state directory of goniod and its journal: scans/<id>/scan.toml (the spec as accepted),
// scans/<id>/views/<n>/ (a view's files) and one SQLite database (WAL, synchronous=FULL). A view
// counts only once its row is committed, and its row is committed only after its files are
// written under a temporary name, fsynced and renamed into place: after a crash, a folder
// without a row is debris and a row always has its files.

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

 private:
  void exec(const std::string& sql) const;
  std::filesystem::path dir_;
  sqlite3* db_ = nullptr;
  mutable std::mutex mutex_;
};

}  // namespace gonio::daemon
