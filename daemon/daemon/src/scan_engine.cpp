#include "gonio/daemon/scan_engine.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <deque>
#include <fstream>
#include <map>
#include <numbers>
#include <random>
#include <sstream>

#include "gonio/base/log.h"
#include "gonio/daemon/bounded_queue.h"
#include "gonio/daemon/reconstruction.h"
#include "gonio/rig/rig_reachability.h"

namespace gonio::daemon {

namespace gd = gonio::drivers;
namespace gp = gonio::planner;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr auto kStorageRetry = std::chrono::seconds(1);  // a state the journal could not take, written again
constexpr const char* kStages[] = {"planned", "moving", "captured"};

double seconds_between(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}
double seconds_since(std::chrono::steady_clock::time_point t) {
  return seconds_between(t, std::chrono::steady_clock::now());
}

gd::Joints home_joints(const gd::RigConfig& rig) {
  gd::Joints j;
  for (const auto& a : rig.axes) j[a.role] = a.home_position;
  return j;
}

Eigen::Vector3d vec_of(const nlohmann::json& v) {
  return {v.at(0).get<double>(), v.at(1).get<double>(), v.at(2).get<double>()};
}

nlohmann::json metrics_json(const gp::ViewMetrics& m) {
  return {{"rank_fraction", m.rank_fraction},
          {"mean_rank", m.mean_rank},
          {"seen_fraction", m.seen_fraction},
          {"median_log10_cov", m.median_log10_cov}};
}

// The 90th percentile over the points of log10 U.
double p90_log10_u(const gp::UncertaintyField& field) {
  std::vector<double> logs(field.size());
  for (std::size_t i = 0; i < logs.size(); ++i) logs[i] = std::log10(field.uncertainty(i));
  if (logs.empty()) return 0.0;
  const std::size_t k = std::min(logs.size() - 1, static_cast<std::size_t>(std::ceil(0.9 * logs.size())) - 1);
  std::nth_element(logs.begin(), logs.begin() + k, logs.end());
  return logs[k];
}

// A view chosen and committed to the planner's state, on its way to the gantry.
struct Planned {
  int index = 0;
  gp::View view;
  gd::Joints joints;
  double gain = 0.0, plan_seconds = 0.0;
  std::size_t evaluations = 0;
  gp::ViewMetrics metrics;
  std::shared_ptr<const SurfaceUncertainty> surface;  // the planner's state after this view
};

// A view photographed, on its way to the disk.
struct Captured {
  Planned planned;
  double wait_seconds = 0.0, move_seconds = 0.0, capture_seconds = 0.0;
  gd::RigPose pose;
  gd::Joints reached;
  rig::HdrCapture capture;
  std::optional<gd::CameraCalibration> calibration;  // what the fit needs of the camera and light
  double light_w_sr = 0.0;
};

// The planner's feedback: the SVBRDF fitted to the committed views, on the planning atlas, as
// the parameters the next view is planned for. Off where the scan turns it off, and off (said
// once) where views cannot be fitted — no calibration, an atlas that does not match.
class Feedback {
 public:
  Feedback(const ScanSpec& spec, const std::filesystem::path& scan_dir, const PlanningSession& session,
           std::shared_ptr<spdlog::logger> log)
      : prior_(spec.planner.beta), log_(std::move(log)) {
    if (!spec.feedback) return;
    ReconstructionOptions o;
    o.atlas = spec.planner.atlas;
    o.folder = "planning-" + std::to_string(o.atlas);
    o.charts = false;  // the planner's own atlas, texel for texel
    // The planner needs the material roughly and soon: fewer clusters and one reassignment.
    o.fit.max_clusters = 3;
    o.fit.rounds = 1;
    // The planner's model is one lobe a texel (its beta): a cluster's further lobes would cost
    // the fit time and give the planner nothing.
    o.fit.max_lobes = 1;
    // Only texels fitted on their own count as known: a texel seen once or twice stays at the
    // prior, so the views go on to measure it rather than plan around a guess.
    o.fit.through_clusters = false;
    try {
      fit_ = std::make_unique<Reconstruction>(spec, scan_dir, o);
      const auto& mine = fit_->object().atlas.texels;
      const auto& planning = session.object().surface.texels;
      if (mine.size() != planning.size() || (!mine.empty() && mine.back().position != planning.back().position))
        off("the reconstruction's atlas does not match the planner's");
    } catch (const std::exception& e) {
      off(e.what());
    }
  }
  bool active() const { return fit_ != nullptr; }

  // Fits views 0..through (sampling those not yet sampled) and rebuilds the planner's state at
  // the fit from every view planned so far.
  void rebase(gp::Evaluator& ev, int through, std::span<const gp::View> planned) {
    try {
      const auto t0 = std::chrono::steady_clock::now();
      for (int j = 0; j <= through; ++j) fit_->add_view(j);
      const auto t1 = std::chrono::steady_clock::now();
      const fit::SvbrdfFit fit = fit_->fit_through(through);
      const auto t2 = std::chrono::steady_clock::now();
      ev.rebase(fit.planner_beta(prior_), planned);
      log_->info(
          "planning for the fit of views 1-{}: {} of {} points fitted, {} clusters (resample {:.2f} s, fit {:.2f} s, "
          "rebase {:.2f} s)",
          through + 1, fit.fitted(), fit.texels(), fit.clusters.size(), seconds_between(t0, t1),
          seconds_between(t1, t2), seconds_since(t2));
    } catch (const ReconstructionError& e) {
      off(e.what());
    }
  }

 private:
  void off(const std::string& why) {
    log_->warn("planning without feedback from the fit: {}", why);
    fit_.reset();
  }
  std::vector<double> prior_;
  std::shared_ptr<spdlog::logger> log_;
  std::unique_ptr<Reconstruction> fit_;
};

// The camera's calibration for a view's record; a calibration file that cannot be read is the
// fit's problem (it says so), not the scan's.
std::optional<gd::CameraCalibration> calibration_of(rig::Rig& rig) {
  try {
    return rig.calibration();
  } catch (const std::invalid_argument& e) {
    base::logger("engine")->warn("no camera calibration in the view's record: {}", e.what());
    return std::nullopt;
  }
}

// How many views of the running scan are committed: the planner's feedback waits on it.
class CommitCount {
 public:
  void set(int n) {
    {
      std::lock_guard lock(m_);
      n_ = n;
    }
    cv_.notify_all();
  }
  void close() {
    {
      std::lock_guard lock(m_);
      closed_ = true;
    }
    cv_.notify_all();
  }
  // Blocks until at least n views are committed; false where the run ended first.
  bool wait_for(int n) {
    std::unique_lock lock(m_);
    cv_.wait(lock, [&] { return n_ >= n || closed_; });
    return n_ >= n;
  }

 private:
  std::mutex m_;
  std::condition_variable cv_;
  int n_ = 0;
  bool closed_ = false;
};

// How a run of a scan ended: its next state and why.
struct Outcome {
  ScanState state = ScanState::completed;
  std::string message;
};

}  // namespace

const char* to_string(ScanState s) {
  return base::enum_name(s).data();
}  // each name a literal
const char* to_string(ViewStage s) {
  return kStages[static_cast<int>(s)];
}

struct ScanEngine::Impl {
  enum class Request { none, pause, abort };

  std::unique_ptr<rig::Rig> rig;
  EngineOptions options;
  std::unique_ptr<Journal> journal;
  std::shared_ptr<rig::RigReachability> reach;
  std::shared_ptr<spdlog::logger> log = base::logger("engine");

  mutable std::mutex mutex;  // guards what follows
  std::condition_variable changed;
  std::deque<std::string> queue;
  std::string active;                                                         // the running scan
  std::map<std::string, std::shared_ptr<const SurfaceUncertainty>> surfaces;  // per scan, the newest
  // When the running scan last made progress (steady clock): the watchdog's health check.
  std::atomic<std::chrono::steady_clock::rep> progressed_at{0};
  Request request = Request::none;
  bool shutdown = false;
  std::thread supervisor;
  // States the journal could not take (a full disk, a failed write): held here, reported as the
  // scans' states, and written again until the journal takes them.
  struct Held {
    ScanState state;
    std::string message;
  };
  std::map<std::string, Held> held;
  std::string storage_fault;  // the newest journal write that failed, while any state is held

  // Held by a running scan for its whole run and by each manual call: one owner of the rig.
  std::mutex rig_mutex;
  // Serialises the lifecycle calls (start, pause, ...): each reads a state and writes the next.
  std::mutex control_mutex;

  Impl(std::unique_ptr<rig::Rig> r, EngineOptions o)
      : rig(std::move(r)),
        options(std::move(o)),
        journal(std::make_unique<Journal>(options.state_dir)),
        reach(std::make_shared<rig::RigReachability>(rig->config())) {
    for (const auto& s : journal->scans()) {
      const ScanState st = base::parse_enum<ScanState>(s.state);
      if (st == ScanState::running || st == ScanState::queued) {
        log->info("scan {} was {} when goniod stopped: resuming it", s.id, s.state);
        record_state(s.id, ScanState::queued, s.state == "running" ? "resumed after a restart" : "");
        queue.push_back(s.id);
      }
    }
    supervisor = std::thread([this] { supervise(); });
  }

  ~Impl() { stop(); }

  void stop() {
    {
      std::lock_guard lock(mutex);
      shutdown = true;
      if (!active.empty()) request = Request::pause;
    }
    changed.notify_all();
    if (supervisor.joinable()) supervisor.join();
    // Last: what the journal never took is lost with the process; the next start goes by the
    // journal (a scan held as aborted there still running, say), so it is named here.
    if (flush_held()) return;
    std::lock_guard lock(mutex);
    for (const auto& [id, h] : held)
      log->error("scan {}: its state {} ({}) could not be journalled before goniod stopped: the journal says otherwise",
                 id, to_string(h.state), h.message);
  }

  ScanRow row(const std::string& id) const {
    auto r = journal->scan(id);
    if (!r) throw ScanError("there is no scan '" + id + "'");
    return *r;
  }

  ScanInfo info(const ScanRow& r) const {
    ScanInfo i;
    i.id = r.id;
    i.state = base::parse_enum<ScanState>(r.state);
    i.message = r.message;
    {
      std::lock_guard lock(mutex);
      if (const auto h = held.find(r.id); h != held.end()) {
        i.state = h->second.state;
        i.message = h->second.message;
      }
    }
    i.views_done = static_cast<int>(journal->views(r.id).size());
    try {
      const ScanSpec spec = ScanSpec::parse(r.spec, r.id);
      i.name = spec.name;
      i.views_total = spec.budget.views;
    } catch (const std::exception& e) {  // an accepted spec parses again, unless the journal was edited
      log->error("scan {}: its spec no longer parses: {}", r.id, e.what());
    }
    return i;
  }

  void keep_surface(std::shared_ptr<const SurfaceUncertainty> s) {
    std::lock_guard lock(mutex);
    surfaces[s->scan] = std::move(s);
  }

  void progressed() { progressed_at = std::chrono::steady_clock::now().time_since_epoch().count(); }

  void stage(const std::string& id, const Planned& p, int total, ViewStage st) {
    progressed();
    if (options.on_stage) options.on_stage({id, p.index, total, st, p.view, p.joints});
  }

  // The scan's state as the engine knows it: held where the journal could not take it.
  ScanState state_of(const std::string& id) const { return info(row(id)).state; }

  // Journals a scan's new state; throws JournalError where the journal cannot take it (the
  // lifecycle calls: the caller hears of it, and nothing changed).
  void set_state(const std::string& id, ScanState s, const std::string& message = {}) {
    {
      std::lock_guard lock(mutex);  // with the held states: flush_held() never writes over this one
      journal->set_state(id, to_string(s), message);
      held.erase(id);
      if (held.empty()) storage_fault.clear();
    }
    announce(id, s, message);
  }

  // The supervisor's set_state: a state the journal cannot take is held in memory, reported as
  // the scan's, and written by flush_held() once the journal takes writes again. A running scan
  // whose state cannot be journalled does not run: it is held paused, the fault named.
  ScanState record_state(const std::string& id, ScanState s, const std::string& message = {}) {
    try {
      set_state(id, s, message);
      return s;
    } catch (const std::exception& e) {
      Held h{s, message};
      if (s == ScanState::running) h = {ScanState::paused, std::string("fault: storage: ") + e.what()};
      log->error("scan {}: the journal cannot take its state {} ({}): held in memory, written again when it can", id,
                 to_string(s), e.what());
      {
        std::lock_guard lock(mutex);
        held[id] = h;
        storage_fault = e.what();
      }
      announce(id, h.state, h.message);
      return h.state;
    }
  }

  // set_state for a scan just taken from the queue at `at`: where the journal cannot take the
  // new state, the scan goes back where it was, and nothing has changed.
  void set_state_or_requeue(const std::string& id, ScanState s, const std::string& message,
                            std::optional<std::size_t> at) {
    try {
      set_state(id, s, message);
    } catch (...) {
      if (at) {
        std::lock_guard lock(mutex);
        queue.insert(queue.begin() + static_cast<std::ptrdiff_t>(std::min(*at, queue.size())), id);
      }
      changed.notify_all();
      throw;
    }
  }

  // Writes the held states again; true when none is left.
  bool flush_held() {
    std::lock_guard lock(mutex);
    for (auto it = held.begin(); it != held.end(); it = held.erase(it)) {
      try {
        journal->set_state(it->first, to_string(it->second.state), it->second.message);
      } catch (const std::exception& e) {
        storage_fault = e.what();
        return false;
      }
      log->info("scan {}: its state {} is journalled now", it->first, to_string(it->second.state));
    }
    storage_fault.clear();
    return true;
  }

  void announce(const std::string& id, ScanState s, const std::string& message) {
    if (message.empty()) {
      log->info("scan {}: {}", id, to_string(s));
    } else {
      log->info("scan {}: {} ({})", id, to_string(s), message);
    }
    changed.notify_all();
    if (!options.on_state) return;
    try {
      options.on_state(info(row(id)));
    } catch (const std::exception& e) {  // the journal cannot be read back: the state is said, not shown
      log->error("scan {}: cannot report its state: {}", id, e.what());
    }
  }

  // Queued in the journal before the supervisor can take it, so "running" never comes first.
  void enqueue(const std::string& id) {
    set_state(id, ScanState::queued);
    {
      std::lock_guard lock(mutex);
      queue.push_back(id);
    }
    changed.notify_all();
  }

  void supervise() {
    for (;;) {
      flush_held();  // a held state goes to the journal before the next run, if it can
      std::string id;
      {
        std::unique_lock lock(mutex);
        // Held states are written again every kStorageRetry until the journal takes them.
        while (!shutdown && queue.empty() && !held.empty()) {
          changed.wait_for(lock, kStorageRetry);
          lock.unlock();
          flush_held();
          lock.lock();
        }
        changed.wait(lock, [&] { return shutdown || !queue.empty(); });
        if (shutdown) return;
        id = queue.front();
        queue.pop_front();
        active = id;
        progressed();  // the run begins: its clock starts now
        request = Request::none;
      }
      if (record_state(id, ScanState::running) != ScanState::running) {  // held paused: the journal took no "running"
        std::lock_guard lock(mutex);
        active.clear();
        changed.notify_all();
        continue;
      }
      Outcome o;
      try {
        o = run(id);
      } catch (const std::exception& e) {  // the run's own bookkeeping: the journal itself failed
        o = {ScanState::paused, std::string("journal: ") + e.what()};
      }
      bool stopping;
      {
        std::lock_guard lock(mutex);
        stopping = shutdown;
      }
      // goniod stopping mid-scan leaves it to be resumed at the next start.
      if (stopping && o.state == ScanState::paused && o.message == "paused") o = {ScanState::queued, "goniod stopped"};
      record_state(id, o.state, o.message);  // before the scan stops being active: wait_idle() sees it
      {
        std::lock_guard lock(mutex);
        active.clear();
        if (shutdown) return;
      }
      changed.notify_all();
    }
  }

  // Connects, clears nothing, homes where an axis is not ready. Throws the device's error.
  void prepare_rig() {
    gd::Gantry& g = rig->gantry();
    if (!g.link().connected()) g.connect();
    if (g.estopped()) throw gd::AxisFault("the gantry is e-stopped: clear it, then resume");
    bool ready = true;
    for (auto* a : g.axes()) ready = ready && a->state() == gd::AxisState::ready;
    if (!ready) {
      log->info("homing the gantry");
      g.home();
    }
    rig->open_devices();
  }

  rig::HdrSettings hdr_settings(const ScanSpec& spec) {
    const gd::CameraConfig& c = rig->config().camera;
    rig::HdrSettings h;
    h.exposure = spec.capture.exposure > 0 ? spec.capture.exposure : c.exposure;
    h.frames = spec.capture.frames;
    h.step = spec.capture.step;
    h.extend = spec.capture.extend;
    h.dark_frames = spec.capture.dark_frames;
    if (!c.response.empty()) h.response = rig::load_response(c.response, c.format);
    return h;
  }

  // The exposures of one view's bracket, dark frames included.
  double exposure_seconds_per_view(const ScanSpec& spec) {
    const rig::HdrSettings h = hdr_settings(spec);
    double bracket = 0.0;
    for (int k = 0; k < h.frames; ++k) bracket += h.exposure * std::pow(h.step, k - (h.frames - 1) / 2.0);
    const bool darks = h.dark_frames && rig->config().light.driver != "fixed";
    return bracket * (darks ? 2.0 : 1.0);
  }

  // Planner units (bounding-sphere radii) of the rig for this object.
  double planning_distance(const geometry::LoadedObject& object) const {
    if (!(object.radius > 0))
      throw std::invalid_argument("the object's size is unknown: give radius_mm in [object] for a built-in shape");
    const double d = rig->config().camera_radius / object.radius;
    if (!(d > 1.0)) throw std::invalid_argument("the object does not fit inside the camera arm's reach");
    return d;
  }

  // A pause or an abort: the running scan is asked to end its run; a queued one leaves the
  // queue, its place kept should its new state not be journalled.
  struct Ended {
    bool running = false;
    std::optional<std::size_t> at;  // its place in the queue, where it was queued
  };
  Ended end_or_dequeue(const std::string& id, Request r) {
    std::lock_guard lock(mutex);
    if (active == id) {
      request = r;
      return {true, std::nullopt};
    }
    const auto it = std::find(queue.begin(), queue.end(), id);
    if (it == queue.end()) return {};
    const auto at = static_cast<std::size_t>(it - queue.begin());
    queue.erase(it);
    return {false, at};
  }

  // One run of a scan (class Run, below): from the last committed view until the budget, a stop,
  // a fault or a request ends it.
  class Run;
  Outcome run(const std::string& id);

  // created | validated -> validated where the scan is valid; its problems in its message otherwise.
  Validation validate_scan(const std::string& id) {
    const ScanState s = base::parse_enum<ScanState>(row(id).state);
    if (s != ScanState::created && s != ScanState::validated)
      throw ScanError("scan " + id + " is " + to_string(s) + ": only a created scan is validated");
    Validation v = validate(id);
    if (v.ok()) {
      set_state(id, ScanState::validated);
    } else {
      std::string all;
      for (const auto& p : v.problems) all += (all.empty() ? "" : "; ") + p;
      journal->set_state(id, "created", all);
    }
    return v;
  }

  Validation validate(const std::string& id) {
    const ScanSpec spec = ScanSpec::parse(row(id).spec, id);
    Validation v;
    try {
      const geometry::LoadedObject object = geometry::load_object(spec.object);
      if (object.mesh.triangles.empty()) v.problems.push_back("[object] mesh: has no triangles");
      const double distance = planning_distance(object);
      const gd::RigConfig& rc = rig->config();
      gd::Joints at = home_joints(rc);
      auto add_move = [&](const gd::Joints& to) {
        v.motion_seconds += rig->gantry().move_time(at, to);  // pure: the configuration's trapezoids
        at = to;
      };
      if (spec.planner.strategy == gp::Strategy::views) {
        for (std::size_t k = 0; k < spec.views.size(); ++k) {
          const gp::View view{distance * spec.views[k].camera, distance * spec.views[k].light};
          if (auto why = reach->why_unreachable(view); !why.empty()) {
            v.problems.push_back("view " + std::to_string(k + 1) + ": " + why);
          } else {
            add_move(*reach->joints(view, at));
          }
        }
      } else {
        // Planned views are not known yet: moves between seeded random reachable views.
        std::mt19937_64 rng(spec.planner.seed);
        std::uniform_real_distribution<double> u(-1.0, 1.0);
        int moves = 0;
        for (int tries = 0; moves < spec.budget.views && tries < 100000; ++tries) {
          const gp::View view{distance * Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized(),
                              distance * Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized()};
          if (auto j = reach->joints(view, at); j && reach->why_unreachable(view).empty()) {
            add_move(*j);
            ++moves;
          }
        }
      }
      v.exposure_seconds = spec.budget.views * exposure_seconds_per_view(spec);
      v.predicted_seconds = v.motion_seconds + v.exposure_seconds;
    } catch (const std::exception& e) {
      v.problems.push_back(e.what());
    }
    return v;
  }
};

// A run's three threads over the state they share, joined by bounded queues: the planner plans
// view k+1 from the state after view k while the gantry moves to and captures view k, and the
// processing thread commits each captured view to the journal, then hands it to the processor.
class ScanEngine::Impl::Run {
 public:
  Run(Impl& engine, std::string id, ScanSpec spec, std::vector<ViewRow> done, rig::HdrSettings hdr)
      : e_(engine),
        id_(std::move(id)),
        spec_(std::move(spec)),
        done_(std::move(done)),
        first_(static_cast<int>(done_.size())),
        total_(spec_.budget.views),
        hdr_(std::move(hdr)),
        planned_(first_),
        committed_(first_) {
    for (const auto& v : done_)
      earlier_ += v.record.value("wait_s", 0.0) + v.record.value("move_s", 0.0) + v.record.value("capture_s", 0.0);
    commits_.set(first_);
  }

  Outcome execute() {
    std::thread planner([this] { plan(); });
    std::thread acquisition([this] { acquire(); });
    std::thread processing([this] { process(); });
    planner.join();
    acquisition.join();
    processing.join();
    return ending();
  }

 private:
  // The first fault or failure wins; every queue closes, so each thread ends.
  void stop_with(Outcome o) {
    {
      std::lock_guard lock(outcome_mutex_);
      if (!outcome_) outcome_ = std::move(o);
    }
    to_acquire_.close();
    to_process_.close();
    commits_.close();
  }

  void plan() {
    try {
      geometry::LoadedObject object = geometry::load_object(spec_.object);
      PlanningOptions po = spec_.planner;
      if (po.evaluator == gp::EvaluatorKind::automatic) po.evaluator = e_.options.evaluator;
      po.distance = e_.planning_distance(object);
      // Views are planned from the rig's centre; the planner's state holds them as the object
      // standing off it saw them (its candidates' gains are taken at the planned positions).
      const Eigen::Vector3d shift = spec_.object.offset / object.radius;
      auto as_seen = [shift](const gp::View& v) { return gp::View{v.camera - shift, v.light - shift}; };
      auto motion = std::make_shared<rig::RigMotionTime>(e_.reach, home_joints(e_.rig->config()),
                                                         e_.exposure_seconds_per_view(spec_));
      PlanningSession session(std::move(object.mesh), po, e_.reach, std::move(motion));
      std::vector<gp::View> listed;
      for (const auto& v : spec_.views) listed.push_back({po.distance * v.camera, po.distance * v.light});
      auto strategy = session.make_strategy(listed);
      gp::Evaluator& ev = session.evaluator();
      gd::Joints near = home_joints(e_.rig->config());
      std::vector<gp::View> so_far;  // every view planned, in order, as the object saw it
      std::optional<gp::View> last;  // the last one, as planned
      for (const auto& v : done_) {  // the state after the committed views, as planned
        last = gp::View{vec_of(v.record.at("camera")), vec_of(v.record.at("light"))};
        so_far.push_back(as_seen(*last));
        ev.commit(so_far.back());
        near = rig::joints_from_json(v.record.at("joints_deg"));
      }
      const SurfacePainter painter(session.object());
      if (!done_.empty())
        e_.keep_surface(std::make_shared<const SurfaceUncertainty>(painter.paint(ev.field(), id_, done_.back().index)));
      Feedback feedback(spec_, e_.journal->scan_dir(id_), session, e_.log);
      strategy->seek(first_);
      strategy->arms_at(last ? &*last : nullptr);
      for (int k = first_; k < total_; ++k) {
        if (!to_acquire_.wait_empty()) return;  // plan only once the gantry has taken the last one
        const auto t0 = std::chrono::steady_clock::now();
        // View k is planned for the fit of views 0..k-2 (k-1 is being photographed): the same
        // parameters however the scan was interrupted.
        if (feedback.active() && k >= 2) {
          if (!commits_.wait_for(k - 1)) return;
          feedback.rebase(ev, k - 2, so_far);
        }
        const auto p = strategy->next(ev);
        if (!p) {
          planner_note_ =
              "stopped after " + std::to_string(k) + " views: no view gains more than " + std::to_string(po.stop_gain);
          break;
        }
        so_far.push_back(as_seen(p->view));
        ev.commit(so_far.back());
        Planned item{k, p->view, {}, p->gain, 0.0, p->evaluations, gp::summarise(ev.field()), nullptr};
        const auto joints = e_.reach->joints(p->view, near);
        if (!joints)
          throw std::logic_error("planned view " + std::to_string(k) +
                                 " is unreachable: " + e_.reach->why_unreachable(p->view));
        item.joints = near = *joints;
        item.plan_seconds = seconds_since(t0);
        item.surface = std::make_shared<const SurfaceUncertainty>(painter.paint(ev.field(), id_, k));
        e_.stage(id_, item, total_, ViewStage::planned);
        const bool full_rank =
            spec_.budget.full_rank_fraction > 0 && item.metrics.rank_fraction.back() >= spec_.budget.full_rank_fraction;
        const bool certain = spec_.budget.p90_log10_u && p90_log10_u(ev.field()) < *spec_.budget.p90_log10_u;
        if (!to_acquire_.push(std::move(item))) return;
        planned_ = k + 1;
        if (full_rank || certain) {
          planner_note_ = full_rank ? "target reached: full rank on the requested fraction of points"
                                    : "target reached: p90 of log10 U below the requested value";
          break;
        }
      }
      to_acquire_.close();
    } catch (const std::exception& e) {
      stop_with({ScanState::failed, std::string("planning: ") + e.what()});
    }
  }

  void acquire() {
    gd::Gantry& g = e_.rig->gantry();
    try {
      for (;;) {
        const auto t_wait = std::chrono::steady_clock::now();
        auto item = to_acquire_.pop();
        const double wait = seconds_since(t_wait);
        if (!item) break;
        {
          std::lock_guard lock(e_.mutex);
          if (e_.request != Request::none) break;
        }
        if (spec_.budget.time > 0 && earlier_ + seconds_since(started_) >= spec_.budget.time) {
          time_spent_ = true;
          break;
        }
        Captured c;
        c.planned = std::move(*item);
        c.wait_seconds = wait;
        e_.stage(id_, c.planned, total_, ViewStage::moving);
        auto t = std::chrono::steady_clock::now();
        g.move_to(c.planned.joints);
        c.move_seconds = seconds_since(t);
        t = std::chrono::steady_clock::now();
        c.reached = g.position();
        c.pose = g.kinematics().forward(c.reached);
        c.capture = rig::capture_hdr(*e_.rig, hdr_);
        c.capture_seconds = seconds_since(t);
        c.calibration = calibration_of(*e_.rig);
        c.light_w_sr = e_.rig->light_intensity();
        e_.stage(id_, c.planned, total_, ViewStage::captured);
        if (!to_process_.push(std::move(c))) break;
      }
    } catch (const gd::DeviceError& e) {
      if (e.reopen()) e_.rig->close_devices();  // opened afresh on resume
      stop_with({ScanState::paused, std::string("fault: ") + e.device() + ": " + e.what()});
    } catch (const std::exception& e) {
      stop_with({ScanState::paused, std::string("fault: ") + e.what()});
    }
    to_process_.close();
    to_acquire_.close();
  }

  void process() {
    while (auto c = to_process_.pop()) {
      const Planned& p = c->planned;
      nlohmann::json record = {{"index", p.index},
                               {"camera", to_json(p.view.camera)},
                               {"light", to_json(p.view.light)},
                               {"joints_deg", rig::joints_to_json(p.joints)},
                               {"reached_joints_deg", rig::joints_to_json(c->reached)},
                               {"camera_in_object_m", to_json(c->pose.camera_in_object)},
                               {"light_in_object_m", to_json(c->pose.light_in_object)},
                               {"gain", p.gain},
                               {"evaluations", p.evaluations},
                               {"metrics", metrics_json(p.metrics)},
                               {"plan_s", p.plan_seconds},
                               {"wait_s", c->wait_seconds},
                               {"move_s", c->move_seconds},
                               {"capture_s", c->capture_seconds},
                               {"exposures_s", c->capture.exposures},
                               {"hdr_frames", hdr_.frames},
                               {"dark_frames", !c->capture.darks.empty()},
                               {"format", gd::to_string(c->capture.image.format)},
                               {"width", c->capture.image.width},
                               {"height", c->capture.image.height},
                               {"valid_fraction", c->capture.valid_fraction},
                               {"camera_device", e_.rig->camera_name()},
                               {"light_w_sr", c->light_w_sr}};
      if (c->calibration) record["calibration"] = rig::calibration_to_json(*c->calibration);
      try {
        e_.journal->commit_view(id_, p.index, record, [&](const std::filesystem::path& dir) {
          rig::write_radiance_exr((dir / "radiance.exr").string(), c->capture.image);
          for (std::size_t k = 0; k < c->capture.bracket.size(); ++k)
            rig::write_frame_png((dir / ("lit_" + std::to_string(k) + ".png")).string(), c->capture.bracket[k]);
          for (std::size_t k = 0; k < c->capture.darks.size(); ++k)
            rig::write_frame_png((dir / ("dark_" + std::to_string(k) + ".png")).string(), c->capture.darks[k]);
          std::ofstream meta(dir / "view.json");
          meta << record.dump(2) << "\n";
          if (!meta) throw JournalError("cannot write '" + (dir / "view.json").string() + "'");
        });
      } catch (const std::exception& e) {
        stop_with({ScanState::paused, std::string("fault: storage: ") + e.what()});
        return;
      }
      ++committed_;
      e_.progressed();
      commits_.set(committed_);
      if (p.surface) e_.keep_surface(p.surface);
      segment_view_seconds_ = seconds_since(started_);
      if (e_.options.processor) {
        try {
          e_.options.processor->process(id_, p.index, c->capture, e_.journal->view_dir(id_, p.index));
        } catch (const std::exception& e) {
          stop_with({ScanState::paused, std::string("fault: processing: ") + e.what()});
          return;
        }
      }
      ViewReport r;
      r.scan = id_;
      r.index = p.index;
      r.total = total_;
      r.view = p.view;
      r.joints = p.joints;
      r.gain = p.gain;
      r.plan_seconds = p.plan_seconds;
      r.move_seconds = c->move_seconds;
      r.capture_seconds = c->capture_seconds;
      r.planner_wait_seconds = c->wait_seconds;
      r.metrics = p.metrics;
      r.eta_seconds = segment_view_seconds_ / (committed_ - first_) * (total_ - committed_);
      e_.log->info("scan {}: view {} of {} committed", id_, p.index + 1, total_);
      if (e_.options.on_view) e_.options.on_view(r);
    }
    commits_.close();  // no more commits: a planner waiting for one stops
  }

  // After the joins: how the run ended.
  Outcome ending() {
    if (outcome_) return *outcome_;
    Request asked;
    {
      std::lock_guard lock(e_.mutex);
      asked = e_.request;
    }
    if (asked == Request::abort) return {ScanState::aborted, "aborted after " + std::to_string(committed_) + " views"};
    if (committed_ >= total_) return {ScanState::completed, ""};
    if (!planner_note_.empty() && committed_ >= planned_) return {ScanState::completed, planner_note_};
    if (time_spent_)
      return {ScanState::completed, "the time budget is spent after " + std::to_string(committed_) + " views"};
    return {ScanState::paused, "paused"};
  }

  Impl& e_;
  const std::string id_;
  const ScanSpec spec_;
  const std::vector<ViewRow> done_;  // the views committed before this run
  const int first_, total_;
  const rig::HdrSettings hdr_;
  double earlier_ = 0.0;  // seconds the scan ran before this run
  const std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();

  BoundedQueue<Planned> to_acquire_{1};
  BoundedQueue<Captured> to_process_{1};  // the gantry runs at most one view ahead of the disk
  std::mutex outcome_mutex_;
  std::optional<Outcome> outcome_;  // guarded by outcome_mutex_
  CommitCount commits_;
  // Each written by one thread and read after the joins.
  std::string planner_note_;  // why the planner ended before the budget (a stop gain, a target)
  int planned_;               // views planned by the end of this run
  bool time_spent_ = false;   // the time budget ended the run
  int committed_;
  double segment_view_seconds_ = 0.0;
};

Outcome ScanEngine::Impl::run(const std::string& id) {
  const ScanSpec spec = ScanSpec::parse(row(id).spec, journal->scan_dir(id).string() + "/scan.toml");
  if (int n = journal->discard_uncommitted(id)) log->info("scan {}: discarded {} uncommitted view folder(s)", id, n);
  const std::vector<ViewRow> done = journal->views(id);
  if (static_cast<int>(done.size()) >= spec.budget.views) return {ScanState::completed, ""};

  std::unique_lock rig_lock(rig_mutex);
  progressed();
  rig::HdrSettings hdr;
  try {
    prepare_rig();
    hdr = hdr_settings(spec);
  } catch (const std::exception& e) {
    return {ScanState::paused, std::string("fault: ") + e.what()};
  }
  return Run(*this, id, spec, done, hdr).execute();
}

ScanEngine::ScanEngine(std::unique_ptr<rig::Rig> rig, EngineOptions options)
    : impl_(std::make_unique<Impl>(std::move(rig), std::move(options))) {}

ScanEngine::~ScanEngine() = default;

std::string ScanEngine::create(const std::string& spec_text, const std::string& source_name,
                               const std::filesystem::path& base) {
  const ScanSpec spec = ScanSpec::parse(spec_text, source_name, base);
  const std::string id = impl_->journal->create_scan(spec.text);
  impl_->log->info("scan {} created from {}", id, source_name);
  return id;
}

Validation ScanEngine::validate(const std::string& id) {
  std::lock_guard control(impl_->control_mutex);
  return impl_->validate_scan(id);
}

void ScanEngine::start(const std::string& id) {
  std::lock_guard control(impl_->control_mutex);
  ScanState s = impl_->state_of(id);
  if (s == ScanState::created) {
    const Validation v = impl_->validate_scan(id);
    if (!v.ok()) throw ScanError("scan " + id + " is not valid: " + impl_->row(id).message);
    s = ScanState::validated;
  }
  if (s != ScanState::validated)
    throw ScanError("scan " + id + " is " + to_string(s) + ": only a validated scan starts");
  impl_->enqueue(id);
}

void ScanEngine::pause(const std::string& id) {
  std::lock_guard control(impl_->control_mutex);
  const auto ended = impl_->end_or_dequeue(id, Impl::Request::pause);
  if (ended.running) return;  // the run ends after the view in flight
  if (!ended.at)
    throw ScanError("scan " + id + " is " + to_string(info(id).state) + ": only a running or queued scan pauses");
  impl_->set_state_or_requeue(id, ScanState::paused, "paused", ended.at);
}

void ScanEngine::resume(const std::string& id) {
  std::lock_guard control(impl_->control_mutex);
  const ScanState s = impl_->state_of(id);
  if (s != ScanState::paused) throw ScanError("scan " + id + " is " + to_string(s) + ": only a paused scan resumes");
  impl_->enqueue(id);
}

void ScanEngine::abort(const std::string& id) {
  std::lock_guard control(impl_->control_mutex);
  const auto ended = impl_->end_or_dequeue(id, Impl::Request::abort);
  if (ended.running) return;  // the run ends after the move in flight
  const ScanState s = impl_->state_of(id);
  if (s == ScanState::completed || s == ScanState::aborted || s == ScanState::failed)
    throw ScanError("scan " + id + " is " + to_string(s) + " already");
  impl_->set_state_or_requeue(id, ScanState::aborted, "aborted", ended.at);
}

void ScanEngine::remove(const std::string& id) {
  std::lock_guard control(impl_->control_mutex);
  const ScanState s = impl_->state_of(id);
  if (s == ScanState::queued || s == ScanState::running)
    throw ScanError("scan " + id + " is " + to_string(s) + ": pause or abort it first");
  impl_->journal->remove_scan(id);
  std::lock_guard lock(impl_->mutex);
  impl_->surfaces.erase(id);
}

ScanInfo ScanEngine::info(const std::string& id) const {
  return impl_->info(impl_->row(id));
}

std::optional<std::string> ScanEngine::unfinished(const std::string& spec_text) const {
  std::optional<std::string> found;
  for (const auto& r : impl_->journal->scans()) {
    const ScanState s = base::parse_enum<ScanState>(r.state);
    if (r.spec == spec_text && s != ScanState::completed && s != ScanState::aborted && s != ScanState::failed)
      found = r.id;
  }
  return found;
}

std::vector<ScanInfo> ScanEngine::scans() const {
  std::vector<ScanInfo> out;
  for (const auto& r : impl_->journal->scans()) out.push_back(impl_->info(r));
  return out;
}

std::vector<ViewRow> ScanEngine::views(const std::string& id) const {
  impl_->row(id);
  return impl_->journal->views(id);
}

std::shared_ptr<const SurfaceUncertainty> ScanEngine::surface(const std::string& id) const {
  impl_->row(id);
  std::lock_guard lock(impl_->mutex);
  const auto it = impl_->surfaces.find(id);
  return it == impl_->surfaces.end() ? nullptr : it->second;
}

Journal& ScanEngine::journal() {
  return *impl_->journal;
}

void ScanEngine::wait_idle() {
  std::unique_lock lock(impl_->mutex);
  impl_->changed.wait(lock, [&] { return impl_->shutdown || (impl_->queue.empty() && impl_->active.empty()); });
}

void ScanEngine::stop() {
  impl_->stop();
}

namespace {
// The rig for a manual call, or ScanError while a scan holds it.
std::unique_lock<std::mutex> manual(std::mutex& m) {
  std::unique_lock lock(m, std::try_to_lock);
  if (!lock.owns_lock()) throw ScanError("a scan is running: pause or abort it first (e-stop is always allowed)");
  return lock;
}
}  // namespace

void ScanEngine::home() {
  auto lock = manual(impl_->rig_mutex);
  gd::Gantry& g = impl_->rig->gantry();
  if (!g.link().connected()) g.connect();
  g.home();
}

void ScanEngine::move(const planner::View& d) {
  auto lock = manual(impl_->rig_mutex);
  gd::Gantry& g = impl_->rig->gantry();
  if (!g.link().connected()) g.connect();
  g.move_to_view(g.kinematics().camera_along(d.camera), g.kinematics().light_along(d.light));
}

void ScanEngine::jog(const std::string& axis, double radians) {
  auto lock = manual(impl_->rig_mutex);
  gd::Gantry& g = impl_->rig->gantry();
  if (!std::isfinite(radians)) throw gd::AxisFault("a jog must be a finite angle");
  gd::ModbusAxis* a = nullptr;
  for (auto* candidate : g.axes())
    if (candidate->name() == axis) a = candidate;
  if (!a) throw ScanError("the rig has no axis '" + axis + "'");
  if (!g.link().connected()) g.connect();
  gd::Joints j = g.position();
  j[a->config().role] += radians;
  g.move_to(j);
}

rig::HdrCapture ScanEngine::capture(rig::HdrSettings settings) {
  auto lock = manual(impl_->rig_mutex);
  gd::Gantry& g = impl_->rig->gantry();
  if (!g.link().connected()) g.connect();
  impl_->rig->open_devices();
  const gd::CameraConfig& c = impl_->rig->config().camera;
  if (!(settings.exposure > 0)) settings.exposure = c.exposure;
  if (settings.response.empty() && !c.response.empty()) settings.response = rig::load_response(c.response, c.format);
  return rig::capture_hdr(*impl_->rig, settings);
}

void ScanEngine::estop() {
  impl_->rig->gantry().estop();
}

void ScanEngine::clear() {
  auto lock = manual(impl_->rig_mutex);
  gd::Gantry& g = impl_->rig->gantry();
  if (!g.link().connected()) g.connect();
  g.clear();
}

std::string ScanEngine::why_rig_unknown() {
  try {
    rig_status();
    return {};
  } catch (const ScanError&) {  // a scan holds the rig: it knows it
    return {};
  } catch (const gd::AxisFault&) {  // a drive in fault answered: its state is known
    return {};
  } catch (const std::exception& e) {
    return std::string("the rig does not answer: ") + e.what();
  }
}

std::string ScanEngine::why_unhealthy(std::chrono::duration<double> stall) const {
  try {
    impl_->journal->scans();
  } catch (const std::exception& e) {
    return std::string("the journal does not answer: ") + e.what();
  }
  std::string active;
  {
    std::lock_guard lock(impl_->mutex);
    active = impl_->active;
  }
  if (active.empty()) return {};
  const auto since =
      std::chrono::steady_clock::now() -
      std::chrono::steady_clock::time_point(std::chrono::steady_clock::duration(impl_->progressed_at.load()));
  if (since <= stall) return {};
  std::ostringstream s;
  s << "scan " << active << " has made no progress for " << std::chrono::duration<double>(since).count()
    << " s (a view planned, moved to, captured or committed): stuck";
  return s.str();
}

std::string ScanEngine::storage_fault() const {
  std::lock_guard lock(impl_->mutex);
  if (impl_->held.empty()) return {};
  std::string ids;
  for (const auto& [id, h] : impl_->held) ids += (ids.empty() ? "" : ", ") + id;
  return impl_->storage_fault + " (the state of scan " + ids + " is held in memory and written again every " +
         std::to_string(std::chrono::duration_cast<std::chrono::seconds>(kStorageRetry).count()) + " s)";
}

std::string ScanEngine::rig_status() {
  auto lock = manual(impl_->rig_mutex);
  gd::Gantry& g = impl_->rig->gantry();
  if (!g.link().connected()) g.connect();
  std::ostringstream s;
  for (auto* a : g.axes()) {
    const auto r = a->read(gd::ModbusAxis::Retry::after_timeout);  // a query: asked again after a timeout
    s << a->name() << " " << gd::to_string(a->state()) << " " << r.position / kDeg << " deg";
    if (!a->fault_message().empty()) s << " (" << a->fault_message() << ")";
    s << "\n";
  }
  return s.str();
}

}  // namespace gonio::daemon
