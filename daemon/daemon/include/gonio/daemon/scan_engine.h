#pragma once
// The scan engine of goniod. One rig, one active scan, a queue behind it. A running scan is three
// threads joined by bounded queues (docs/engine.md, "A run of a scan"):
//   planner     — owns the planning session (and its GL context): plans view v+1 from the state
//                 after view v, committed as planned (H does not depend on pixel values);
//   acquisition — owns the rig: joint targets, the move, the light, the HDR bracket;
//   processing  — writes the view's files and its journal row, then hands the view on.
// So the gantry moves to and photographs view v while v+1 is being planned. No exception escapes
// a thread: a device fault pauses the scan naming it (resume after clear), a bad object fails it.
// Every time a scan (re)starts running, the planner's state is rebuilt from the journalled views
// and the strategy seeks to the next index: a scan resumed after a crash, a pause or a fault
// plans exactly the views an uninterrupted one would.

#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "gonio/base/names.h"
#include "gonio/daemon/journal.h"
#include "gonio/daemon/scan_spec.h"
#include "gonio/daemon/surface_uncertainty.h"
#include "gonio/rig/rig.h"

namespace gonio::daemon {

enum class ScanState { created, validated, queued, running, paused, completed, aborted, failed };
const char* to_string(ScanState s);

inline constexpr std::pair<ScanState, std::string_view> kScanStateNames[] = {
    {ScanState::created, "created"}, {ScanState::validated, "validated"}, {ScanState::queued, "queued"},
    {ScanState::running, "running"}, {ScanState::paused, "paused"},       {ScanState::completed, "completed"},
    {ScanState::aborted, "aborted"}, {ScanState::failed, "failed"}};
constexpr const auto& enum_names(ScanState) {
  return kScanStateNames;
}

// A request the engine refuses (an unknown scan, a transition its state does not allow, manual
// control while a scan runs); what() says why.
class ScanError : public std::runtime_error {
 public:
  // A scan id from a request may hold anything: quoted visibly.
  explicit ScanError(const std::string& what) : std::runtime_error(base::visible(what)) {}
};

struct ScanInfo {
  std::string id, name;
  ScanState state = ScanState::created;
  std::string message;  // the fault or refusal that put it in this state
  int views_done = 0, views_total = 0;
};

// What one committed view took, as the main job prints it.
struct ViewReport {
  std::string scan;
  int index = 0, total = 0;  // 0-based index of views_total
  planner::View view;        // planner units: bounding-sphere radii
  drivers::Joints joints;
  double gain = 0.0;
  double plan_seconds = 0.0, move_seconds = 0.0, capture_seconds = 0.0;
  double planner_wait_seconds = 0.0;  // the gantry idle, waiting for this view to be planned
  planner::ViewMetrics metrics;       // the surface after this view
  double eta_seconds = 0.0;
};

// A view on its way, before it is committed: planned (committed to the planner's state), the
// gantry moving to it, photographed.
enum class ViewStage { planned, moving, captured };
const char* to_string(ViewStage s);

struct ViewProgress {
  std::string scan;
  int index = 0, total = 0;
  ViewStage stage = ViewStage::planned;
  planner::View view;  // planner units
  drivers::Joints joints;
};

struct Validation {
  std::vector<std::string> problems;  // each names the view or key
  double predicted_seconds = 0.0;     // motion (trapezoids) + exposures
  double motion_seconds = 0.0, exposure_seconds = 0.0;
  bool ok() const { return problems.empty(); }
};

// Called on the processing thread for each committed view: the reconstruction's resampling and
// refit plug in here. The default does nothing.
class ViewProcessor {
 public:
  virtual ~ViewProcessor() = default;
  virtual void process(const std::string& scan, int index, const rig::HdrCapture& capture,
                       const std::filesystem::path& view_dir) = 0;
};

struct EngineOptions {
  std::filesystem::path state_dir;
  // For scans that do not name one.
  planner::EvaluatorKind evaluator = planner::EvaluatorKind::automatic;
  // Observers, called on the engine's threads; they must not call back into the engine.
  std::function<void(const ScanInfo&)> on_state;
  std::function<void(const ViewReport&)> on_view;
  std::function<void(const ViewProgress&)> on_stage;
  std::shared_ptr<ViewProcessor> processor;
};

class ScanEngine {
 public:
  // Opens the journal and requeues every scan that was running or queued when goniod stopped.
  // The rig is connected lazily, when a scan or a manual call needs it.
  ScanEngine(std::unique_ptr<rig::Rig> rig, EngineOptions options);
  ~ScanEngine();  // stop()s first
  ScanEngine(const ScanEngine&) = delete;
  ScanEngine& operator=(const ScanEngine&) = delete;

  // A new scan from a spec (state created). Throws ConfigError for a spec that does not parse.
  std::string create(const std::string& spec_text, const std::string& source_name = "scan",
                     const std::filesystem::path& base = {});
  // Checks the object, the options and every given view against the rig; created -> validated.
  Validation validate(const std::string& id);
  // validated (validating first where created) -> queued. Throws ScanError.
  void start(const std::string& id);
  // running -> paused once the view in flight is committed; queued -> paused.
  void pause(const std::string& id);
  // paused -> queued (re-homing first where the rig needs it).
  void resume(const std::string& id);
  // Stops the scan after the move in flight, keeping every committed view.
  void abort(const std::string& id);
  void remove(const std::string& id);  // not while queued or running

  ScanInfo info(const std::string& id) const;
  // The newest scan of exactly this spec (as accepted) that is neither completed, aborted nor
  // failed: what a restarted `goniod --run` goes on with instead of starting again.
  std::optional<std::string> unfinished(const std::string& spec_text) const;
  std::vector<ScanInfo> scans() const;
  std::vector<ViewRow> views(const std::string& id) const;
  // The planner's uncertainty on the object after the newest committed view (or the views a
  // run resumed from); null where the scan has not run since this engine started.
  std::shared_ptr<const SurfaceUncertainty> surface(const std::string& id) const;
  Journal& journal();
  // Blocks until no scan is queued or running, or the engine stops.
  void wait_idle();
  // Ends the running scan after its view in flight, leaving it queued for the next start (as
  // after a crash, but with nothing to discard), and runs nothing more. Idempotent.
  void stop();

  // Manual control: refused with ScanError while a scan runs, except estop(). Motion is the
  // gantry's: refused with AxisFault beyond a soft limit or too close together.
  void home();
  void move(const planner::View& directions);
  void jog(const std::string& axis, double radians);
  // An HDR capture at the gantry's present pose (settings.exposure 0: the rig's).
  rig::HdrCapture capture(rig::HdrSettings settings);
  void estop();  // any time, from any thread
  void clear();
  std::string rig_status();

  // Service health (goniod's systemd readiness and watchdog), any thread. Why the rig's state is
  // not known yet (the rig does not answer), or empty: every axis answered (homed or not, or in
  // fault), or a scan holds the rig.
  std::string why_rig_unknown();
  // Why the engine is unhealthy, or empty: the journal does not answer, or the running scan has
  // made no progress (a view planned, moved to, captured or committed) for `stall` (a stuck
  // planner, rig or disk).
  std::string why_unhealthy(std::chrono::duration<double> stall) const;
  // Empty, or why the journal took no write of late: a scan's state held in memory instead (a
  // full disk), written again until it is taken. goniod goes on serving meanwhile.
  std::string storage_fault() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gonio::daemon
