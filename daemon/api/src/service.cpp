#include "gonio/api/service.h"

#include <systemd/sd-daemon.h>

#include <cstring>

#include "gonio/daemon/log.h"

namespace gonio::api {

namespace {
void notify(const char* state) {
  // < 0: the socket is there but the message did not go; 0: not under systemd.
  if (const int r = sd_notify(0, state); r < 0)
    daemon::logger("goniod")->error("sd_notify {}: {}", state, std::strerror(-r));
}
}  // namespace

ServiceNotifier::ServiceNotifier(std::function<bool()> healthy) : healthy_(std::move(healthy)) {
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
}

void ServiceNotifier::ready() { notify("READY=1"); }

void ServiceNotifier::stopping() {
  {
    std::lock_guard lock(m_);
    stop_ = true;
  }
  cv_.notify_all();
  notify("STOPPING=1");
}

void ServiceNotifier::run() {
  auto log = daemon::logger("goniod");
  std::unique_lock lock(m_);
  while (!stop_) {
    lock.unlock();
    bool ok = false;
    try {
      ok = healthy_();
    } catch (const std::exception& e) {
      log->error("health check: {}", e.what());
    }
    if (ok) {
      notify("WATCHDOG=1");
    } else {
      log->error("health check failed: no watchdog ping (systemd restarts goniod after WatchdogSec)");
    }
    lock.lock();
    cv_.wait_for(lock, interval_ / 2, [&] { return stop_; });
  }
}

}  // namespace gonio::api
