#pragma once
// One Modbus connection (TCP, or RTU on a serial line) that the axes on it share, each with its
// own unit id.

#include <atomic>
#include <cstdint>
#include <mutex>
#include <stdexcept>
#include <string>

#include "gonio/device/device_error.h"
#include "gonio/device/rig_config.h"

typedef struct _modbus modbus_t;

namespace gonio::drivers {

// A request that failed: no answer in time, a lost connection, an exception from the device.
class LinkError : public DeviceError {
 public:
  explicit LinkError(const std::string& what) : DeviceError(DeviceKind::link, what) {}
};
// A request that had no answer in time.
class LinkTimeout : public LinkError {
 public:
  using LinkError::LinkError;
};

class ModbusLink {
 public:
  explicit ModbusLink(Connection connection);
  ~ModbusLink();
  ModbusLink(const ModbusLink&) = delete;
  ModbusLink& operator=(const ModbusLink&) = delete;

  // Connects if not connected: up to reconnect_attempts retries, the delay doubling from
  // reconnect_backoff. Throws LinkError. The back-off sleeps with the link released, so that
  // write_urgent() from another thread need not wait for it; each connection attempt holds the
  // link (a TCP attempt is bounded by `timeout`).
  void connect();
  bool connected() const;
  // Counts since construction, readable from any thread without waiting for the link:
  // connections made after the first, and connection attempts that failed (retries included).
  int reconnections() const { return reconnections_; }
  int failed_attempts() const { return failed_attempts_; }
  const std::string& peer() const { return peer_; }

  // Holding registers. A request that meets a connection the peer closed is made again once on
  // a new connection; any other failure (a timeout, an exception from the device) throws
  // LinkError and drops the connection, so that the next request reconnects: a caller never
  // carries on as if nothing had happened. Not connected,
  // a request first connects as connect() does, back-off included.
  void read(int unit, int address, int count, std::uint16_t* out);
  // The same read, asked once more after a timeout (LinkTimeout), on a fresh connection and with
  // the link released in between, so that an e-stop need not wait for both. For queries outside
  // motion (connecting, `gonio rig status`), where an answer lost once costs nothing. A read that
  // watches a move keeps read()'s single timeout, so that a hung peer is a fault at once; and a
  // write is never made again after a timeout: the drive may have acted on it.
  void query(int unit, int address, int count, std::uint16_t* out);
  void write(int unit, int address, int count, const std::uint16_t* values);
  // The same write for the e-stop, which must not wait seconds behind a reconnect: not
  // connected, it makes one connection attempt, with no back-off; throws LinkError if that or
  // the write fails. It waits only for a request or a connection attempt already on the link
  // (each bounded by `timeout`), never for another caller's back-off.
  void write_urgent(int unit, int address, int count, const std::uint16_t* values);

 private:
  // Connects if not connected, unlocking `lock` for each back-off sleep (another caller may
  // connect meanwhile); at most 1 + retries attempts. Throws LinkError.
  void open_locked(std::unique_lock<std::mutex>& lock, int retries);
  // One connection attempt; false with `why` set when it fails.
  bool attempt_locked(std::string& why);
  void close_locked();
  // A request on the connection (opened with up to `retries` retries), taken again once on a
  // fresh connection where the peer had closed it. Throws LinkError.
  template <class Request>
  void request_locked(std::unique_lock<std::mutex>& lock, int retries, const std::string& what, Request request);
  void write_locked(std::unique_lock<std::mutex>& lock, int retries, int unit, int address, int count,
                    const std::uint16_t* values);
  [[noreturn]] void fail_locked(const std::string& what);

  Connection c_;
  std::string peer_;
  modbus_t* ctx_ = nullptr;
  bool ever_connected_ = false;
  std::atomic<int> reconnections_{0}, failed_attempts_{0};
  mutable std::mutex mutex_;
};

}  // namespace gonio::drivers
