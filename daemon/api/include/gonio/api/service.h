#pragma once
// goniod under systemd (Type=notify; systemd/goniod.service): READY=1 once the rig's state is
// known, WATCHDOG=1 while the engine's health check passes, STOPPING=1 on the way out; STATUS=
// says what goniod waits for or why the pings stopped. Outside systemd ($NOTIFY_SOCKET unset)
// each call does nothing.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

namespace gonio::api {

class ServiceNotifier {
 public:
  // Both checks return why not (empty: fine). `unhealthy` is called from the watchdog thread
  // every half WatchdogSec; a call that fails (or hangs) stops the pings, and systemd restarts
  // goniod. `degraded` (optional) is asked with it: what goniod serves through but a person
  // should know (a journal that takes no writes), said in STATUS= while the pings go on, since
  // a restart would not mend it.
  explicit ServiceNotifier(std::function<std::string()> unhealthy, std::function<std::string()> degraded = {});
  ~ServiceNotifier();  // stops both threads
  ServiceNotifier(const ServiceNotifier&) = delete;
  ServiceNotifier& operator=(const ServiceNotifier&) = delete;

  // On a thread of its own: asks `not_ready` every `retry` until it returns empty, saying why
  // in STATUS= meanwhile, then sends READY=1.
  void ready_when(std::function<std::string()> not_ready, std::chrono::milliseconds retry);
  bool is_ready() const { return ready_; }
  void stopping();  // also ends the pings and the wait for readiness
  // The watchdog interval systemd asked for ($WATCHDOG_USEC); zero without one.
  std::chrono::microseconds watchdog() const { return interval_; }

 private:
  void run();
  std::function<std::string()> unhealthy_, degraded_;
  std::chrono::microseconds interval_{0};
  std::atomic<bool> ready_{false};
  std::mutex notify_m_;  // READY=1 and the pings in the order they happen
  std::mutex m_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::thread thread_, ready_thread_;
};

}  // namespace gonio::api
