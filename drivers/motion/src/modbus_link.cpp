#include "gonio/motion/modbus_link.h"

#include <cerrno>
#include <chrono>
#include <cmath>
#include <thread>

#include <modbus/modbus.h>

namespace gonio::drivers {

ModbusLink::ModbusLink(Connection connection) : c_(std::move(connection)) {
  peer_ = c_.device.empty() ? c_.host + ":" + std::to_string(c_.port) : c_.device;
}

ModbusLink::~ModbusLink() {
  std::lock_guard lock(mutex_);
  close_locked();
}

bool ModbusLink::connected() const {
  std::lock_guard lock(mutex_);
  return ctx_ != nullptr;
}

void ModbusLink::close_locked() {
  if (!ctx_) return;
  modbus_close(ctx_);
  modbus_free(ctx_);
  ctx_ = nullptr;
}

bool ModbusLink::attempt_locked(std::string& why) {
  modbus_t* ctx = c_.device.empty() ? modbus_new_tcp(c_.host.c_str(), c_.port)
                                    : modbus_new_rtu(c_.device.c_str(), c_.baud, 'N', 8, 1);
  if (!ctx) throw LinkError("cannot set up Modbus for " + peer_ + ": " + modbus_strerror(errno));
  const auto us = static_cast<std::uint32_t>(std::lround(c_.timeout * 1e6));
  modbus_set_response_timeout(ctx, us / 1000000, us % 1000000);  // bounds a TCP connect too
  if (modbus_connect(ctx) == 0) {
    ctx_ = ctx;
    if (ever_connected_) ++reconnections_;
    ever_connected_ = true;
    return true;
  }
  why = modbus_strerror(errno);
  modbus_free(ctx);
  ++failed_attempts_;
  return false;
}

void ModbusLink::open_locked(std::unique_lock<std::mutex>& lock, int retries) {
  double delay = c_.reconnect_backoff;
  std::string last;
  for (int attempt = 0; attempt <= retries; ++attempt) {
    if (attempt > 0) {
      lock.unlock();  // an e-stop (write_urgent) must not wait for this
      std::this_thread::sleep_for(std::chrono::duration<double>(delay));  // backoff, not synchronisation
      lock.lock();
      delay *= 2.0;
    }
    if (ctx_) return;  // connected, perhaps by another caller during the back-off
    if (attempt_locked(last)) return;
  }
  throw LinkError("cannot connect to " + peer_ + ": " + last);
}

void ModbusLink::connect() {
  std::unique_lock lock(mutex_);
  open_locked(lock, c_.reconnect_attempts);
}

void ModbusLink::fail_locked(const std::string& what) {
  const int err = errno;
  const std::string message = what + " on " + peer_ + " failed: " + modbus_strerror(err);
  close_locked();
  if (err == ETIMEDOUT) throw LinkTimeout(message);
  throw LinkError(message);
}

namespace {
// The peer closed the connection (it restarted, something between dropped it): worth one more
// try on a fresh connection. A timeout is not: a peer that hangs must become a fault quickly.
bool connection_lost(int err) {
  return err == ECONNRESET || err == EPIPE || err == ENOTCONN || err == EBADF;
}
}  // namespace

template <class Request>
void ModbusLink::request_locked(std::unique_lock<std::mutex>& lock, int retries, const std::string& what, Request r) {
  for (int attempt = 0;; ++attempt) {
    open_locked(lock, retries);
    if (r()) return;
    if (attempt == 0 && connection_lost(errno)) {
      close_locked();
      continue;
    }
    fail_locked(what);
  }
}

void ModbusLink::read(int unit, int address, int count, std::uint16_t* out) {
  std::unique_lock lock(mutex_);
  request_locked(lock, c_.reconnect_attempts,
                 "reading " + std::to_string(count) + " registers at " + std::to_string(address) + " of unit " +
                     std::to_string(unit),
                 [&] {
                   modbus_set_slave(ctx_, unit);
                   return modbus_read_registers(ctx_, address, count, out) == count;
                 });
}

void ModbusLink::query(int unit, int address, int count, std::uint16_t* out) {
  try {
    read(unit, address, count, out);
  } catch (const LinkTimeout&) {
    read(unit, address, count, out);  // the connection that timed out is closed: a fresh one
  }
}

void ModbusLink::write_locked(std::unique_lock<std::mutex>& lock, int retries, int unit, int address, int count,
                              const std::uint16_t* values) {
  // Holding registers take the same values twice without harm, so a write may be repeated.
  request_locked(lock, retries,
                 "writing " + std::to_string(count) + " registers at " + std::to_string(address) + " of unit " +
                     std::to_string(unit),
                 [&] {
                   modbus_set_slave(ctx_, unit);
                   return modbus_write_registers(ctx_, address, count, values) == count;
                 });
}

void ModbusLink::write(int unit, int address, int count, const std::uint16_t* values) {
  std::unique_lock lock(mutex_);
  write_locked(lock, c_.reconnect_attempts, unit, address, count, values);
}

void ModbusLink::write_urgent(int unit, int address, int count, const std::uint16_t* values) {
  std::unique_lock lock(mutex_);
  write_locked(lock, 0, unit, address, count, values);  // one connection attempt: no back-off
}

}  // namespace gonio::drivers
