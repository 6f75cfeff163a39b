#include "gonio/api/event_bus.h"

#include <algorithm>

namespace gonio::api {

namespace {
std::uint64_t microseconds_now() {
  return static_cast<std::uint64_t>(
      std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch())
          .count());
}
nlohmann::json vec(const Eigen::Vector3d& v) {
  return {v.x(), v.y(), v.z()};
}
}  // namespace

EventBus::EventBus(std::size_t window)
    : window_(std::max<std::size_t>(window, 1)), base_(microseconds_now()), next_(base_) {}

std::uint64_t EventBus::publish(std::string type, nlohmann::json data) {
  std::uint64_t id;
  {
    std::lock_guard lock(m_);
    id = next_++;
    events_.push_back({id, std::move(type), std::move(data)});
    if (events_.size() > window_) events_.pop_front();
  }
  cv_.notify_all();
  return id;
}

EventBus::Batch EventBus::wait_after(std::uint64_t after, std::chrono::milliseconds timeout) const {
  std::unique_lock lock(m_);
  const bool unknown = after >= next_ || after + 1 < base_;
  cv_.wait_for(lock, timeout, [&] { return closed_ || unknown || next_ - 1 > after; });
  Batch b;
  b.closed = closed_;
  // An id this bus never gave (from an earlier goniod, or a future one) is a gap too.
  if (unknown) {
    b.gap = true;
    after = events_.empty() ? next_ - 1 : events_.front().id - 1;
  } else if (!events_.empty() && after + 1 < events_.front().id) {
    b.gap = true;
  }
  for (const auto& e : events_)
    if (e.id > after) b.events.push_back(e);
  return b;
}

std::uint64_t EventBus::last_id() const {
  std::lock_guard lock(m_);
  return next_ - 1;
}

void EventBus::close() {
  {
    std::lock_guard lock(m_);
    closed_ = true;
  }
  cv_.notify_all();
}

nlohmann::json to_json(const daemon::ScanInfo& i) {
  return {{"id", i.id},
          {"name", i.name},
          {"state", daemon::to_string(i.state)},
          {"message", i.message},
          {"views_done", i.views_done},
          {"views_total", i.views_total}};
}

nlohmann::json to_json(const daemon::ViewReport& r) {
  return {{"scan", r.scan},
          {"index", r.index},
          {"total", r.total},
          {"camera", vec(r.view.camera)},
          {"light", vec(r.view.light)},
          {"joints_deg", rig::joints_to_json(r.joints)},
          {"gain", r.gain},
          {"plan_s", r.plan_seconds},
          {"move_s", r.move_seconds},
          {"capture_s", r.capture_seconds},
          {"wait_s", r.planner_wait_seconds},
          {"metrics",
           {{"rank_fraction", r.metrics.rank_fraction},
            {"mean_rank", r.metrics.mean_rank},
            {"seen_fraction", r.metrics.seen_fraction},
            {"median_log10_cov", r.metrics.median_log10_cov}}},
          {"eta_s", r.eta_seconds}};
}

nlohmann::json to_json(const daemon::ViewProgress& p) {
  return {{"scan", p.scan},
          {"index", p.index},
          {"total", p.total},
          {"stage", daemon::to_string(p.stage)},
          {"camera", vec(p.view.camera)},
          {"light", vec(p.view.light)},
          {"joints_deg", rig::joints_to_json(p.joints)}};
}

void publish_engine_events(EventBus& bus, daemon::EngineOptions& options) {
  auto state = std::move(options.on_state);
  auto view = std::move(options.on_view);
  auto stage = std::move(options.on_stage);
  options.on_state = [&bus, state](const daemon::ScanInfo& i) {
    if (state) state(i);
    bus.publish("scan", to_json(i));
    if (i.message.rfind("fault: ", 0) == 0) bus.publish("fault", {{"scan", i.id}, {"message", i.message}});
  };
  options.on_view = [&bus, view](const daemon::ViewReport& r) {
    if (view) view(r);
    bus.publish("view", to_json(r));
  };
  options.on_stage = [&bus, stage](const daemon::ViewProgress& p) {
    if (stage) stage(p);
    bus.publish(std::string("view_") + daemon::to_string(p.stage), to_json(p));
  };
}

}  // namespace gonio::api
