#include "gonio/drivers/modbus_link.h"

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
  const std::string why = modbus_strerror(errno);
  close_locked();
  throw LinkError(what + " on " + peer_ + " failed: " + why);
}

void ModbusLink::read(int unit, int address, int count, std::uint16_t* out) {
  std::unique_lock lock(mutex_);
  open_locked(lock, c_.reconnect_attempts);
  modbus_set_slave(ctx_, unit);
  if (modbus_read_registers(ctx_, address, count, out) != count)
    fail_locked("reading " + std::to_string(count) + " registers at " + std::to_string(address) + " of unit " + std::to_string(unit));
}

void ModbusLink::write_locked(int unit, int address, int count, const std::uint16_t* values) {
  modbus_set_slave(ctx_, unit);
  if (modbus_write_registers(ctx_, address, count, values) != count)
    fail_locked("writing " + std::to_string(count) + " registers at " + std::to_string(address) + " of unit " + std::to_string(unit));
}

void ModbusLink::write(int unit, int address, int count, const std::uint16_t* values) {
  std::unique_lock lock(mutex_);
  open_locked(lock, c_.reconnect_attempts);
  write_locked(unit, address, count, values);
}

void ModbusLink::write_urgent(int unit, int address, int count, const std::uint16_t* values) {
  std::unique_lock lock(mutex_);
  open_locked(lock, 0);  // one attempt: no retry, so no back-off
  write_locked(unit, address, count, values);
}

}  // namespace gonio::drivers
