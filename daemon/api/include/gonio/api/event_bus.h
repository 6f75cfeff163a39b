#pragma once
// The events goniod tells its clients (GET /v1/events): scan state changes, each view planned,
// moving, captured and committed, faults, e-stops. Fed by the engine's observers and the API's own rig calls; a window
// of the newest events is kept so that a client reconnecting with Last-Event-ID misses none within it.
//
// Ids are consecutive and begin at this bus's start time in microseconds since the epoch: an id
// from an earlier goniod is older than the window of a later one, never mistaken for a new event.

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "gonio/daemon/scan_engine.h"

namespace gonio::api {

struct Event {
  std::uint64_t id = 0;
  std::string type;  // scan | view_planned | view_moving | view_captured | view | fault | rig | estop | snapshot
  nlohmann::json data;
};

class EventBus {
 public:
  explicit EventBus(std::size_t window = 4096);

  // Any thread; takes only the bus's lock (safe inside the engine's observers).
  std::uint64_t publish(std::string type, nlohmann::json data);

  struct Batch {
    std::vector<Event> events;  // every retained event after the asked id, oldest first
    bool gap = false;           // some events after the asked id are no longer retained
    bool closed = false;        // the bus is closed: the stream ends
  };
  // The events after `after`, waiting up to `timeout` for one where there is none yet.
  Batch wait_after(std::uint64_t after, std::chrono::milliseconds timeout) const;

  std::uint64_t last_id() const;  // the newest event's id; first_id() - 1 before any
  std::uint64_t first_id() const { return base_; }
  std::size_t window() const { return window_; }

  // Wakes every waiter for good (goniod stopping).
  void close();

 private:
  const std::size_t window_;
  const std::uint64_t base_;
  mutable std::mutex m_;
  mutable std::condition_variable cv_;
  std::deque<Event> events_;
  std::uint64_t next_;
  bool closed_ = false;
};

// JSON of what the engine reports, as the events and the routes give it.
nlohmann::json to_json(const daemon::ScanInfo& i);
nlohmann::json to_json(const daemon::ViewReport& r);    // a committed view: "view"
nlohmann::json to_json(const daemon::ViewProgress& p);  // "view_planned", "view_moving", "view_captured"

// Sets options.on_state, on_view and on_stage to publish "scan", "view", "view_<stage>" and (for
// a state whose message names a fault) "fault" events, after calling the observers already set.
void publish_engine_events(EventBus& bus, daemon::EngineOptions& options);

}  // namespace gonio::api
