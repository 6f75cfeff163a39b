#pragma once
// What gonioctl does, for its thin main: each command one API call (or the event stream),
// printed for people or, with json, as goniod's own JSON for scripts; an exit code that says
// how it went (docs/api.md).

#include <iosfwd>
#include <string>

#include <nlohmann/json.hpp>

#include "gonio/api/client.h"

namespace gonio::api {

// gonioctl's exit codes.
enum Exit : int {
  kOk = 0,                // done (with --follow: the scan completed)
  kRefused = 1,           // goniod refused the request (400, 403, 405, 409, 413, 422)
  kUsage = 2,             // bad arguments, or a file that cannot be read
  kUnreachable = 3,       // no answer from goniod
  kUnauthorized = 4,      // 401: no token, or the wrong one
  kNotFound = 5,          // 404: no such scan, view or route
  kServerError = 6,       // 5xx: goniod failed (a fault of the rig: 503)
  kScanNotCompleted = 7,  // --follow: the scan ended paused, aborted or failed
};
int exit_code(int http_status);

// One line of a view event for a progress display: "view 3/12  ETA 42 s  rank 0-4: ...".
std::string progress_line(const nlohmann::json& view);

class Ctl {
 public:
  Ctl(Client& client, bool json, std::ostream& out, std::ostream& err)
      : c_(client), json_(json), out_(out), err_(err) {}

  // One request, its reply printed; returns the exit code.
  int call(const std::string& method, const std::string& path, const std::string& body = {},
           const std::string& content_type = "application/json");
  // POST /v1/scans with the file's spec; prints the new scan's id. Sets `id`.
  int create(const std::string& file, std::string& id);
  // Starts a scan (an id, or a spec file created first); with follow, shows its progress from
  // the event stream until it ends.
  int start(const std::string& id_or_file, bool follow, bool tty);
  // Writes a view's frame (png or exr) to `to`.
  int frame(const std::string& id, const std::string& n, const std::string& kind, const std::string& to);
  // Prints events (JSON lines: {"id", "event", "data"}) until `count` (0: forever) have come.
  int events(const std::string& last_event_id, int count);

 private:
  int print(const Reply& r);
  Client& c_;
  bool json_;
  std::ostream& out_;
  std::ostream& err_;
};

}  // namespace gonio::api
