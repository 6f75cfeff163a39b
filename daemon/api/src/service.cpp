#include "gonio/api/service.h"

#include <systemd/sd-daemon.h>

#include <cstring>

#include "gonio/base/log.h"

namespace gonio::api {

namespace {
void notify(const std::string& state) {
  // < 0: the socket is there but the message did not go; 0: not under systemd.
  if (const int r = sd_notify(0, state.c_str()); r < 0)
    base::logger("goniod")->error("sd_notify {}: {}", state, std::strerror(-r));
}
}  // namespace

ServiceNotifier::ServiceNotifier(std::function<std::string()> unhealthy, std::function<std::string()> degraded)
    : unhealthy_(std::move(unhealthy)), degraded_(std::move(degraded)) {
  std::uint64_t usec = 0;
  if (sd_watchdog_enabled(0, &usec) > 0 && usec > 0) {
    interval_ = std::chrono::microseconds(usec);
    thread_ = std::thread([this] { run(); });
  }
}

ServiceNotifier::~ServiceNotifier() {
  {
    std::lock_guard lock(m_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  if (ready_thread_.joinable()) ready_thread_.join();
}

void ServiceNotifier::ready_when(std::function<std::string()> not_ready, std::chrono::milliseconds retry) {
  ready_thread_ = std::thread([this, not_ready = std::move(not_ready), retry] {
    auto log = base::logger("goniod");
    std::string said;
    std::unique_lock lock(m_);
    while (!stop_) {
      lock.unlock();
      std::string why;
      try {
        why = not_ready();
      } catch (const std::exception& e) {
        why = e.what();
      }
      if (why.empty()) {
        // Ready and READY=1 as one step: no watchdog ping comes before it, none after stopping.
        std::lock_guard said_lock(notify_m_);
        {
          std::lock_guard stop_lock(m_);
          if (stop_) return;
        }
        ready_ = true;
        notify("READY=1\nSTATUS=ready");
        return;
      }
      if (why != said) log->warn("not ready: {}", why);
      said = why;
      notify("STATUS=waiting: " + why);
      lock.lock();
      cv_.wait_for(lock, retry, [&] { return stop_; });
    }
  });
}

void ServiceNotifier::stopping() {
  std::lock_guard said_lock(notify_m_);  // STOPPING=1 after any READY=1, never before it
  {
    std::lock_guard lock(m_);
    stop_ = true;
  }
  cv_.notify_all();
  notify("STOPPING=1");
}

void ServiceNotifier::run() {
  auto log = base::logger("goniod");
  std::unique_lock lock(m_);
  bool failing = false, was_degraded = false;
  while (!stop_) {
    lock.unlock();
    std::string why, degraded;
    try {
      why = unhealthy_();
      if (degraded_) degraded = degraded_();
    } catch (const std::exception& e) {
      why = e.what();
    }
    {
      std::lock_guard said_lock(notify_m_);
      if (!ready_) {
        // not ready yet: systemd's start timeout, not the watchdog, covers a rig that never answers
      } else if (why.empty() && !degraded.empty()) {
        notify("WATCHDOG=1\nSTATUS=degraded: " + degraded);
        was_degraded = true;
      } else if (why.empty()) {
        notify(failing || was_degraded ? "WATCHDOG=1\nSTATUS=ready" : "WATCHDOG=1");
        was_degraded = false;
      } else {
        if (!failing)
          log->error("health check failed, no watchdog ping (systemd restarts goniod after WatchdogSec): {}", why);
        notify("STATUS=unhealthy: " + why);
      }
    }
    if (ready_) {  // before readiness nothing is pinged, so nothing fails or resumes
      if (failing && why.empty()) log->info("health check passes again: watchdog pings resume");
      failing = !why.empty();
    }
    lock.lock();
    cv_.wait_for(lock, interval_ / 2, [&] { return stop_; });
  }
}

}  // namespace gonio::api
