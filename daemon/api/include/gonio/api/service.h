#pragma once
// goniod under systemd (Type=notify; systemd/goniod.service): READY=1 once the engine and the API
// serve, WATCHDOG=1 while a health check passes, STOPPING=1 on the way out. Outside systemd
// ($NOTIFY_SOCKET unset) each call does nothing.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

namespace gonio::api {

class ServiceNotifier {
 public:
  // `healthy` is called from the watchdog thread every half WatchdogSec; a call that fails (or
  // hangs) stops the pings, and systemd restarts goniod.
  explicit ServiceNotifier(std::function<bool()> healthy);
  ~ServiceNotifier();  // stops the watchdog thread
  ServiceNotifier(const ServiceNotifier&) = delete;
  ServiceNotifier& operator=(const ServiceNotifier&) = delete;

  void ready();
  void stopping();  // also ends the pings
  // The watchdog interval systemd asked for ($WATCHDOG_USEC); zero without one.
  std::chrono::microseconds watchdog() const { return interval_; }

 private:
  void run();
  std::function<bool()> healthy_;
  std::chrono::microseconds interval_{0};
  std::mutex m_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace gonio::api
