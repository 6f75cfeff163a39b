#include "gonio/sim/sim_server.h"

#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <deque>
#include <fstream>
#include <mutex>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <thread>

#include "gonio/base/log.h"

namespace gonio::sim {

namespace {

using Clock = std::chrono::steady_clock;
constexpr int kInjection = 32;  // per-axis fault-injection registers 32-34 (sim_server.h)
constexpr double kHardLimitMargin = 5.0 * std::numbers::pi / 180.0;  // end stops beyond the soft limits
constexpr double kStep = 1e-3;                                       // simulated seconds per integration step
constexpr double kMaxSteps = 10000;                                  // per advance(): see there

// Modbus TCP as gonio-sim speaks it (Modbus Application Protocol 1.1b3, Messaging on TCP/IP 1.0b).
constexpr std::size_t kHeader = 7;  // MBAP: transaction id, protocol id, length, unit id
enum Function : std::uint8_t {
  kReadHolding = 0x03,
  kWriteSingle = 0x06,
  kWriteMultiple = 0x10,
  kMaskWrite = 0x16,
  kReadWriteMultiple = 0x17,
};
enum Exception : std::uint8_t {
  kIllegalFunction = 0x01,
  kIllegalAddress = 0x02,
  kIllegalValue = 0x03,
  kServerFailure = 0x04,
  kGatewayTarget = 0x0B,
};
// Answers a client leaves unread before it is closed: it is not reading, and memory is bounded.
constexpr std::size_t kMaxUnsent = 64 * 1024;

std::uint16_t be16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] << 8 | p[1]);
}
void put16(std::string& s, std::uint16_t v) {
  s += static_cast<char>(v >> 8);
  s += static_cast<char>(v & 0xff);
}
double seconds(Clock::duration d) {
  return std::chrono::duration<double>(d).count();
}

// One client: the bytes of a request not yet complete, answers waiting for their (delayed) time,
// answers the socket has not taken yet.
struct Connection {
  int fd = -1;
  std::string in;
  std::deque<std::pair<Clock::time_point, std::string>> pending;
  std::size_t pending_bytes = 0;
  std::string out;
  Clock::time_point heard, request_began;  // last bytes received; first byte of the request in `in`
};

// Fault codes gonio-sim reports in the fault register.
enum Fault : std::uint16_t { kNone = 0, kFollowing = 1, kDrive = 2, kLimit = 3 };

struct Axis {
  drivers::AxisConfig cfg;
  drivers::RegisterProfile p;       // the axis's own, from the configuration
  std::vector<std::uint16_t> regs;  // its holding registers
  double pos = 0;                   // counts (actual)
  double commanded = 0;             // the profile's position (differs from pos when stalled)
  double target = 0;                // counts
  bool moving = false, homing = false, homed = false;
  bool stalled = false, limit_low = false, limit_high = false, quick_stopped = false;
  std::uint16_t fault = kNone;
  std::uint16_t last_control = 0;
  double hard_min = 0, hard_max = 0, following = 0, home = 0;

  double reg(int address, int bits) const { return static_cast<double>(p.decode(&regs[address], bits)); }
  double band() const { return p.position_band >= 0 ? std::max(1.0, reg(p.position_band, p.width)) : 1.0; }

  // A move as the registers describe it (velocity and acceleration in the profile's units).
  void begin_commanded() {
    begin(reg(p.target_position, p.width), reg(p.velocity, p.velocity_width) * p.velocity_unit,
          reg(p.acceleration, p.acceleration_width) * p.acceleration_unit);
  }
  bool may_start() const {
    return (last_control & p.enable) && !(last_control & p.quick_stop) && !quick_stopped && !fault && homed;
  }

  // The move in progress: a trapezoid from rest at `from` to `target`, t seconds in.
  double from = 0, t = 0, vmax = 1, amax = 1;

  // A pressed limit switch lets the drive move only away from it: a move towards it is refused
  // with the limit fault (false).
  bool begin(double to, double v, double a) {
    if ((limit_high && to > commanded) || (limit_low && to < commanded)) {
      fault = kLimit;
      moving = homing = false;
      return false;
    }
    from = commanded;
    target = to;
    vmax = std::max(1.0, v);
    amax = std::max(1.0, a);
    t = 0;
    moving = target != commanded;
    return true;
  }

  // Distance covered after t seconds of a trapezoidal move of length D from rest.
  static double covered(double D, double v, double a, double t) {
    const double ta = v / a;
    if (D >= v * ta) {  // reaches cruise speed
      const double total = D / v + ta;
      if (t >= total) return D;
      if (t < ta) return 0.5 * a * t * t;
      if (t < total - ta) return 0.5 * a * ta * ta + v * (t - ta);
      return D - 0.5 * a * (total - t) * (total - t);
    }
    const double total = 2.0 * std::sqrt(D / a);
    if (t >= total) return D;
    if (t < 0.5 * total) return 0.5 * a * t * t;
    return D - 0.5 * a * (total - t) * (total - t);
  }

  void step(double dt) {
    if (!moving || fault) return;
    t += dt;
    const double D = std::abs(target - from);
    const double s = covered(D, vmax, amax, t);
    // Exactly the target once the distance is covered: from + D need not round back to it.
    commanded = s >= D ? target : from + (target >= from ? s : -s);
    if (!stalled) pos = commanded;
    if (std::abs(commanded - pos) > following) {
      fault = kFollowing;
      moving = homing = false;
    }
    // An end stop trips moving outwards; moving back (the only way a pressed switch allows)
    // releases it once the axis is inside its hard limit again.
    const double at = pos / cfg.counts_per_radian;
    const bool up = target > from;
    if ((at < hard_min && !up) || (at > hard_max && up)) {
      (at < hard_min ? limit_low : limit_high) = true;
      fault = kLimit;
      moving = homing = false;
    }
    if (limit_high && pos < from && at <= hard_max) limit_high = false;
    if (limit_low && pos > from && at >= hard_min) limit_low = false;
    if (moving && s >= D && pos == target) {
      moving = false;
      if (homing) {
        homing = false;
        homed = true;
      }
    }
  }

  // The control word's rising edges.
  void control(std::uint16_t w) {
    const std::uint16_t rising = w & ~last_control;
    last_control = w;
    if (rising & p.fault_reset) {
      // As real drives: the fault clears with a limit switch still pressed (the status keeps
      // the switch's bit), so that the axis can be moved off it; a stall persists.
      if (!stalled) fault = kNone;
      if (fault == kNone) commanded = pos;
      quick_stopped = false;
    }
    if (rising & p.quick_stop) quick_stopped = true;  // latches until a fault reset
    if (quick_stopped || (w & p.quick_stop)) {        // and holds while commanded
      moving = homing = false;
      commanded = pos;
      target = pos;
      return;
    }
    if (rising & p.stop) {
      // Halts where it is (the simulation does not ramp a stop down).
      moving = homing = false;
      commanded = pos;
      target = pos;
    }
    if (!(w & p.enable) || fault) return;
    if (rising & p.home) {
      if (begin(home, cfg.max_velocity * cfg.counts_per_radian, cfg.max_acceleration * cfg.counts_per_radian)) {
        homed = false;
        homing = true;
        moving = true;
        // Already at home: done at the next step.
      }
    }
    if ((rising & p.start) && may_start()) begin_commanded();
  }

  void publish() {
    std::uint16_t* r = regs.data();
    p.encode(std::llround(pos), &r[p.actual_position]);
    std::uint16_t s = 0;
    if (last_control & p.enable) s |= p.enabled;
    if (homed) s |= p.homed;
    if (moving) s |= p.moving;
    if (!moving && homed && std::abs(pos - target) <= band()) s |= p.in_position;
    if (fault) s |= p.fault;
    if (limit_low) s |= p.limit_low;
    if (limit_high) s |= p.limit_high;
    if (quick_stopped) s |= p.quick_stopped;
    r[p.status] = s;
    r[p.fault_code] = fault;
  }
};

}  // namespace

struct SimServer::Impl {
  drivers::RigConfig rig;
  SimOptions o;
  std::shared_ptr<spdlog::logger> log = base::logger("sim");
  int listen_fd = -1, port = 0;
  std::vector<Connection> clients;  // the serving thread's alone
  std::vector<Axis> axes;
  std::vector<std::uint16_t> control_regs = std::vector<std::uint16_t>(8);
  std::vector<std::uint16_t> lamp_regs;  // the Modbus lamp, where there is one
  Clock::time_point start = Clock::now();
  double sim_time = 0;  // simulated seconds integrated so far
  Clock::time_point hang_until{};
  double reply_delay = 0;
  bool drop = false;
  bool lamp_failed = false;  // the lamp's unit answers every request with a device failure
  std::atomic<bool> camera_failed{false};
  std::atomic<bool> stopping{false};
  std::atomic<int> open_count{0};
  std::atomic<long> refused{0}, timed_out{0};
  Clock::time_point accept_paused_until{}, last_refusal_logged{};
  std::thread thread;
  std::vector<ReceivedTarget> targets;
  std::ofstream target_log;
  mutable std::mutex mutex;  // the simulation: the axes, the registers, the injections

  Axis* axis_by_name(const std::string& n) {
    for (auto& a : axes)
      if (a.cfg.name == n) return &a;
    throw std::invalid_argument("gonio-sim has no axis '" + n + "'");
  }
  Axis* axis_by_unit(int unit) {
    for (auto& a : axes)
      if (a.cfg.unit == unit) return &a;
    return nullptr;
  }

  // Integrates up to now in 1 ms steps, at most kMaxSteps of them: further behind (a time scale
  // this machine cannot integrate at 1 ms) the steps grow, so that no request waits without
  // bound. Moves stay exact (trapezoids in closed form); end stops and following errors are
  // then checked less often.
  void advance() {
    const double now = o.time_scale * seconds(Clock::now() - start);
    const double dt = std::max(kStep, (now - sim_time) / kMaxSteps);
    while (sim_time + dt <= now) {
      for (auto& a : axes) a.step(dt);
      sim_time += dt;
    }
  }

  // Every register write ends here, whatever function code carried it: the registers take the
  // values, then the unit acts on what changed: a drive on its target (entered in the target
  // log), its fault injection and its control word; the control unit on its commands.
  void write(std::vector<std::uint16_t>& regs, Axis* axis, int address, const std::uint16_t* values, int count) {
    std::copy(values, values + count, regs.begin() + address);
    auto touched = [&](int reg, int n) { return address < reg + n && reg < address + count; };
    if (axis) {
      Axis& a = *axis;
      if (touched(a.p.target_position, a.p.words())) {
        const auto value = a.p.decode(&regs[a.p.target_position]);
        targets.push_back({a.cfg.unit, value});
        if (target_log) target_log << a.cfg.name << " " << a.cfg.unit << " " << value << "\n" << std::flush;
        if (!a.p.start && a.may_start()) a.begin_commanded();  // drives whose target write starts the move
      }
      std::uint16_t* inject = &regs[kInjection];
      if (touched(kInjection, 3)) {
        a.stalled = inject[0] != 0;
        if (inject[1]) a.fault = kDrive;
        if (inject[2]) {
          (inject[2] == 1 ? a.limit_low : a.limit_high) = true;
          a.fault = kLimit;
        }
        inject[1] = inject[2] = 0;
      }
      if (touched(a.p.control, 1)) a.control(regs[a.p.control]);
      a.publish();
    } else if (&regs == &control_regs) {
      if (regs[0]) drop = true;
      if (regs[1]) hang_until = Clock::now() + std::chrono::milliseconds(regs[1]);
      reply_delay = regs[2] / 1000.0;
      if (touched(3, 1)) camera_failed = regs[3] != 0;
      regs[0] = regs[1] = 0;
    }
  }

  // The PDU answering one request's PDU (function code first; at least one byte) to `unit`.
  std::string respond(int unit, const std::uint8_t* pdu, std::size_t len) {
    const std::uint8_t fc = pdu[0];
    auto exception = [&](Exception code) { return std::string{static_cast<char>(fc | 0x80), static_cast<char>(code)}; };
    advance();
    Axis* axis = axis_by_unit(unit);
    std::vector<std::uint16_t>* regs = axis                                             ? &axis->regs
                                       : unit == kControlUnit                           ? &control_regs
                                       : (!lamp_regs.empty() && unit == rig.light.unit) ? &lamp_regs
                                                                                        : nullptr;
    if (!regs) return exception(kGatewayTarget);
    if (regs == &lamp_regs && lamp_failed) return exception(kServerFailure);
    if (axis) axis->publish();
    const auto size = static_cast<int>(regs->size());
    auto read = [&](std::string body, int address, int count) {
      body += static_cast<char>(2 * count);
      for (int i = 0; i < count; ++i) put16(body, (*regs)[address + i]);
      return body;
    };
    // Each function: a well-formed request (its length, its quantities), then addresses inside
    // the unit's registers, then the effect: a refused request changes nothing.
    switch (fc) {
      case kReadHolding: {
        if (len != 5) return exception(kIllegalValue);
        const int address = be16(pdu + 1), count = be16(pdu + 3);
        if (count < 1 || count > 125) return exception(kIllegalValue);
        if (address + count > size) return exception(kIllegalAddress);
        return read(std::string(1, static_cast<char>(fc)), address, count);
      }
      case kWriteSingle: {
        if (len != 5) return exception(kIllegalValue);
        const int address = be16(pdu + 1);
        if (address >= size) return exception(kIllegalAddress);
        const std::uint16_t value = be16(pdu + 3);
        write(*regs, axis, address, &value, 1);
        return std::string(reinterpret_cast<const char*>(pdu), 5);
      }
      case kWriteMultiple: {
        if (len < 6) return exception(kIllegalValue);
        const int address = be16(pdu + 1), count = be16(pdu + 3), bytes = pdu[5];
        if (count < 1 || count > 123 || bytes != 2 * count || len != 6u + bytes) return exception(kIllegalValue);
        if (address + count > size) return exception(kIllegalAddress);
        std::vector<std::uint16_t> values(count);
        for (int i = 0; i < count; ++i) values[i] = be16(pdu + 6 + 2 * i);
        write(*regs, axis, address, values.data(), count);
        return std::string(reinterpret_cast<const char*>(pdu), 5);
      }
      case kMaskWrite: {
        if (len != 7) return exception(kIllegalValue);
        const int address = be16(pdu + 1);
        if (address >= size) return exception(kIllegalAddress);
        const std::uint16_t and_mask = be16(pdu + 3), or_mask = be16(pdu + 5);
        const auto value = static_cast<std::uint16_t>(((*regs)[address] & and_mask) | (or_mask & ~and_mask));
        write(*regs, axis, address, &value, 1);
        return std::string(reinterpret_cast<const char*>(pdu), 7);
      }
      case kReadWriteMultiple: {
        if (len < 10) return exception(kIllegalValue);
        const int read_address = be16(pdu + 1), read_count = be16(pdu + 3);
        const int write_address = be16(pdu + 5), write_count = be16(pdu + 7), bytes = pdu[9];
        if (read_count < 1 || read_count > 125 || write_count < 1 || write_count > 121 || bytes != 2 * write_count ||
            len != 10u + bytes)
          return exception(kIllegalValue);
        if (read_address + read_count > size || write_address + write_count > size) return exception(kIllegalAddress);
        std::vector<std::uint16_t> values(write_count);
        for (int i = 0; i < write_count; ++i) values[i] = be16(pdu + 10 + 2 * i);
        write(*regs, axis, write_address, values.data(), write_count);  // the write comes before the read
        return read(std::string(1, static_cast<char>(fc)), read_address, read_count);
      }
      default:
        return exception(kIllegalFunction);
    }
  }

  // One whole request (MBAP header, then the PDU) answered; nothing while the server hangs.
  // `delay`: how late the answer is due.
  std::optional<std::string> answer(const std::uint8_t* adu, std::size_t n, double& delay) {
    std::lock_guard lock(mutex);
    if (Clock::now() < hang_until) return std::nullopt;  // heard, not answered
    delay = reply_delay;
    const std::string pdu = respond(adu[6], adu + kHeader, n - kHeader);
    std::string reply(reinterpret_cast<const char*>(adu), 4);  // transaction and protocol ids
    put16(reply, static_cast<std::uint16_t>(pdu.size() + 1));
    reply += static_cast<char>(adu[6]);
    return reply + pdu;
  }

  bool dropping() {
    std::lock_guard lock(mutex);
    return drop;
  }

  // Answers the complete requests at the front of c.in, in order, and keeps the rest. False,
  // with why, where the bytes cannot be Modbus TCP (a protocol id other than 0, a length outside
  // 2...254): no later request can be found in them, so the connection must close.
  bool consume(Connection& c, Clock::time_point now, std::string& why) {
    std::size_t at = 0;
    bool ok = true;
    while (c.in.size() - at >= kHeader) {
      const auto* adu = reinterpret_cast<const std::uint8_t*>(c.in.data() + at);
      const int protocol = be16(adu + 2), length = be16(adu + 4);
      if (protocol != 0) {
        why = "protocol id " + std::to_string(protocol) + " is not Modbus's (0)";
        ok = false;
        break;
      }
      if (length < 2 || length > 254) {
        why = "a request of length " + std::to_string(length) + " (Modbus TCP: 2 to 254)";
        ok = false;
        break;
      }
      const std::size_t n = 6 + static_cast<std::size_t>(length);
      if (c.in.size() - at < n) break;
      double delay = 0;
      if (auto reply = answer(adu, n, delay)) {
        auto due = now + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(delay));
        if (!c.pending.empty()) due = std::max(due, c.pending.back().first);  // answers keep their order
        c.pending_bytes += reply->size();
        c.pending.emplace_back(due, std::move(*reply));
      }
      at += n;
      if (dropping()) break;  // the connection goes, the rest unanswered
    }
    c.in.erase(0, at);
    return ok;
  }

  // `level`: info for a timeout (counted), warn for a client that misbehaves, debug otherwise.
  void close_client(Connection& c, const std::string& why, spdlog::level::level_enum level = spdlog::level::debug) {
    if (c.fd < 0) return;
    if (level == spdlog::level::info) ++timed_out;
    log->log(level, "closing connection {}: {}", c.fd, why);
    ::close(c.fd);
    c.fd = -1;
    --open_count;
  }

  // Hands the answers that are due to the socket, as much as it takes.
  void flush(Connection& c, Clock::time_point now) {
    while (!c.pending.empty() && c.pending.front().first <= now) {
      c.pending_bytes -= c.pending.front().second.size();
      c.out += c.pending.front().second;
      c.pending.pop_front();
    }
    while (c.fd >= 0 && !c.out.empty()) {
      const ssize_t n = ::send(c.fd, c.out.data(), c.out.size(), MSG_NOSIGNAL);
      if (n > 0) {
        c.out.erase(0, static_cast<std::size_t>(n));
      } else if (n < 0 && errno == EINTR) {
        continue;
      } else if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        if (c.out.size() > kMaxUnsent)
          close_client(c, std::to_string(c.out.size()) + " bytes of answers left unread: the client is not reading",
                       spdlog::level::warn);
        return;
      } else {
        close_client(c, std::string("cannot send: ") + std::strerror(errno));
      }
    }
  }

  void receive(Connection& c, Clock::time_point now) {
    char buf[4096];
    for (int reads = 0; reads < 16 && c.fd >= 0; ++reads) {  // 64 kB at most per turn: fair to the others
      const ssize_t n = ::recv(c.fd, buf, sizeof buf, 0);
      if (n == 0) return close_client(c, "the client closed it");
      if (n < 0) {
        if (errno == EINTR) continue;
        if (errno != EAGAIN && errno != EWOULDBLOCK)
          close_client(c, std::string("cannot receive: ") + std::strerror(errno));
        return;
      }
      const std::size_t before = c.in.size();
      c.in.append(buf, static_cast<std::size_t>(n));
      c.heard = now;
      std::string why;
      if (!consume(c, now, why)) return close_client(c, "it sent " + why, spdlog::level::warn);
      if (c.pending_bytes > kMaxUnsent)  // delayed answers piling up behind a client that keeps asking
        return close_client(c, std::to_string(c.pending_bytes) + " bytes of delayed answers waiting",
                            spdlog::level::warn);
      // A request still incomplete began now unless its first bytes were there before.
      if (!c.in.empty() && (before == 0 || c.in.size() <= static_cast<std::size_t>(n))) c.request_began = now;
      flush(c, now);
    }
  }

  void accept_all(Clock::time_point now) {
    for (;;) {
      const int fd = ::accept4(listen_fd, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
      if (fd < 0) {
        if (errno == EINTR || errno == ECONNABORTED) continue;
        if (errno == EAGAIN || errno == EWOULDBLOCK) return;
        // Out of descriptors or memory: those served keep being served; try again shortly.
        log->error("cannot accept a connection ({} open): {}; trying again in 100 ms", open_count.load(),
                   std::strerror(errno));
        accept_paused_until = now + std::chrono::milliseconds(100);
        return;
      }
      if (static_cast<int>(clients.size()) >= o.max_connections) {
        ::close(fd);
        const long n = ++refused;
        if (now - last_refusal_logged > std::chrono::seconds(1)) {
          log->warn("refusing connections beyond the maximum of {} ({} refused so far)", o.max_connections, n);
          last_refusal_logged = now;
        }
        continue;
      }
      const int one = 1;
      ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);  // answers leave at once
      Connection c;
      c.fd = fd;
      c.heard = now;
      clients.push_back(std::move(c));
      ++open_count;
    }
  }

  // Closes the connections that left a request incomplete too long, or said nothing too long.
  void expire(Clock::time_point now) {
    for (auto& c : clients) {
      if (c.fd < 0) continue;
      if (!c.in.empty() && seconds(now - c.request_began) > o.request_timeout)
        close_client(c, fmt::format("a request left incomplete for {} s", o.request_timeout), spdlog::level::info);
      else if (c.in.empty() && c.pending.empty() && c.out.empty() && seconds(now - c.heard) > o.idle_timeout)
        close_client(c, fmt::format("silent for {} s", o.idle_timeout), spdlog::level::info);
    }
  }

  void serve() {
    std::vector<pollfd> fds;
    while (!stopping) {
      if (dropping()) {
        for (auto& c : clients) close_client(c, "fault injection: every connection dropped");
        clients.clear();
        std::lock_guard lock(mutex);
        drop = false;
      }
      Clock::time_point now = Clock::now();
      expire(now);
      std::erase_if(clients, [](const Connection& c) { return c.fd < 0; });
      // Wakes at least every 20 ms to notice stop(), dropped connections and timeouts.
      Clock::duration wait = std::chrono::milliseconds(20);
      fds.clear();
      fds.push_back({listen_fd, static_cast<short>(now >= accept_paused_until ? POLLIN : 0), 0});
      for (const auto& c : clients) {
        fds.push_back({c.fd, static_cast<short>(POLLIN | (c.out.empty() ? 0 : POLLOUT)), 0});
        if (!c.pending.empty()) wait = std::min(wait, std::max(Clock::duration::zero(), c.pending.front().first - now));
      }
      const int ms = static_cast<int>(std::chrono::ceil<std::chrono::milliseconds>(wait).count());
      if (::poll(fds.data(), fds.size(), ms) < 0) {
        if (errno == EINTR || errno == ENOMEM) continue;
        throw std::runtime_error(std::string("cannot wait for connections: ") + std::strerror(errno));
      }
      now = Clock::now();
      const std::size_t polled = fds.size() - 1;  // clients accepted below were not polled
      for (std::size_t i = 0; i < polled; ++i) {
        Connection& c = clients[i];
        const short ev = fds[i + 1].revents;
        if (ev & (POLLIN | POLLHUP | POLLERR)) receive(c, now);  // a hang-up or an error shows in recv
        if (ev & POLLNVAL) close_client(c, "not a descriptor");
      }
      for (auto& c : clients) flush(c, now);  // answers that fell due, and those the socket left
      if (fds[0].revents & POLLIN) accept_all(now);
    }
  }
};

SimServer::SimServer(const drivers::RigConfig& rig, SimOptions options) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.rig = rig;
  m.o = options;
  if (options.max_connections < 1)
    throw std::invalid_argument("the simulator's max_connections must be at least 1, not " +
                                std::to_string(options.max_connections));
  if (!(options.idle_timeout > 0) || !(options.request_timeout > 0))
    throw std::invalid_argument("the simulator's idle_timeout and request_timeout must be positive seconds");
  if (!options.target_log.empty()) {
    m.target_log.open(options.target_log, std::ios::app);
    if (!m.target_log) throw std::runtime_error("cannot write the target log '" + options.target_log + "'");
  }
  for (const auto& c : rig.axes) {
    // The drivers know nothing of the simulator, so its reserved unit is refused here.
    if (c.unit == kControlUnit)
      throw std::runtime_error("simulated axis '" + c.name + "' is on unit " + std::to_string(kControlUnit) +
                               ", the simulator's control unit: give it another unit id");
    Axis a;
    a.cfg = c;
    a.p = c.profile;
    const drivers::RegisterProfile& p = a.p;
    const std::pair<int, int> used[] = {{p.target_position, p.words()},
                                        {p.actual_position, p.words()},
                                        {p.velocity, drivers::RegisterProfile::words(p.velocity_width)},
                                        {p.acceleration, drivers::RegisterProfile::words(p.acceleration_width)},
                                        {p.control, 1},
                                        {p.status, 1},
                                        {p.fault_code, 1},
                                        {p.position_band, p.words()}};
    int registers = kInjection + 3;
    for (auto [address, n] : used) {
      if (address < 0) continue;
      if (address < kInjection + 3 && kInjection < address + n)
        throw std::runtime_error("simulated axis '" + c.name + "': profile '" + p.name +
                                 "' uses registers 32-34, which the simulator keeps for fault injection");
      registers = std::max(registers, address + n);
    }
    a.hard_min = c.soft_min - kHardLimitMargin;
    a.hard_max = c.soft_max + kHardLimitMargin;
    // The end stops lie beyond the soft limits; the actual position must be reportable there.
    for (double end : {a.hard_min, a.hard_max}) {
      const double n = std::abs(end * c.counts_per_radian) + 1;
      if (n > (p.width == 16 ? 32767.0 : 2147483647.0))
        throw std::runtime_error("simulated axis '" + c.name +
                                 "': its end stops (5 deg beyond the soft limits) lie beyond the " +
                                 std::to_string(p.width) + "-bit position register of profile '" + p.name + "'");
    }
    a.regs.assign(static_cast<std::size_t>(registers), 0);
    a.following = options.following_error * c.counts_per_radian;
    a.home = std::llround(c.home_position * c.counts_per_radian);
    a.publish();
    m.axes.push_back(a);
  }
  if (rig.light.driver == "modbus") {
    if (rig.light.unit == kControlUnit)
      throw std::runtime_error("the simulated lamp's unit " + std::to_string(kControlUnit) +
                               " is the simulator's control unit");
    m.lamp_regs.assign(static_cast<std::size_t>(std::max(rig.light.switch_register, rig.light.intensity_register) + 1),
                       0);
    m.lamp_regs[rig.light.intensity_register] = static_cast<std::uint16_t>(rig.light.intensity_full_scale);
  }
  m.listen_fd = ::socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (m.listen_fd < 0)
    throw std::runtime_error(std::string("the simulator cannot open a socket: ") + std::strerror(errno));
  const int one = 1;
  ::setsockopt(m.listen_fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);  // a restarted sim takes its port at once
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = htons(static_cast<std::uint16_t>(options.port));
  socklen_t len = sizeof addr;
  if (options.port < 0 || options.port > 65535 ||
      ::bind(m.listen_fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 ||
      ::listen(m.listen_fd, SOMAXCONN) != 0 ||
      ::getsockname(m.listen_fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    const std::string why = options.port < 0 || options.port > 65535 ? "not a TCP port" : std::strerror(errno);
    ::close(m.listen_fd);
    throw std::runtime_error("cannot listen on 127.0.0.1:" + std::to_string(options.port) + ": " + why);
  }
  m.port = ntohs(addr.sin_port);
}

SimServer::~SimServer() {
  stop();
  Impl& m = *impl_;
  for (auto& c : m.clients)
    if (c.fd >= 0) ::close(c.fd);
  if (m.listen_fd >= 0) ::close(m.listen_fd);
}

int SimServer::port() const {
  return impl_->port;
}
void SimServer::start() {
  impl_->thread = std::thread([this] {
    try {
      impl_->serve();
    } catch (const std::exception& e) {  // never past the thread: said, and the serving ends
      impl_->log->error("the simulator stops serving: {}", e.what());
    }
  });
}
void SimServer::run() {
  impl_->serve();
}
void SimServer::stop() {
  impl_->stopping = true;
  if (impl_->thread.joinable()) impl_->thread.join();
}

void SimServer::drop_connections() {
  std::lock_guard lock(impl_->mutex);
  impl_->drop = true;
}
void SimServer::hang_for(double s) {
  std::lock_guard lock(impl_->mutex);
  impl_->hang_until = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
}
void SimServer::set_reply_delay(double s) {
  std::lock_guard lock(impl_->mutex);
  impl_->reply_delay = s;
}
void SimServer::stall(const std::string& axis, bool stalled) {
  std::lock_guard lock(impl_->mutex);
  impl_->axis_by_name(axis)->stalled = stalled;
}
void SimServer::drive_fault(const std::string& axis, int code) {
  std::lock_guard lock(impl_->mutex);
  Axis* a = impl_->axis_by_name(axis);
  a->fault = static_cast<std::uint16_t>(code ? kDrive : kNone);
  if (!code) a->limit_low = a->limit_high = false;  // healthy again: no switch pressed either
  a->moving = a->homing = false;
  a->publish();
}
void SimServer::hit_limit(const std::string& axis, bool high) {
  std::lock_guard lock(impl_->mutex);
  Axis* a = impl_->axis_by_name(axis);
  (high ? a->limit_high : a->limit_low) = true;
  a->fault = kLimit;
  a->moving = a->homing = false;
  a->publish();
}
void SimServer::lamp_fault(bool failed) {
  std::lock_guard lock(impl_->mutex);
  impl_->lamp_failed = failed;
}
void SimServer::camera_fault(bool failed) {
  impl_->camera_failed = failed;
}
bool SimServer::camera_failed() const {
  return impl_->camera_failed;
}

drivers::Joints SimServer::joints() {
  std::lock_guard lock(impl_->mutex);
  impl_->advance();
  drivers::Joints j;
  for (const auto& a : impl_->axes) j[a.cfg.role] = a.pos / a.cfg.counts_per_radian;
  return j;
}

double SimServer::lamp() const {
  std::lock_guard lock(impl_->mutex);
  const Impl& m = *impl_;
  if (m.lamp_regs.empty()) return 1.0;
  const std::vector<std::uint16_t>& r = m.lamp_regs;
  if (!r[m.rig.light.switch_register]) return 0.0;
  return std::min(1.0, static_cast<double>(r[m.rig.light.intensity_register]) / m.rig.light.intensity_full_scale);
}

SimServer::ConnectionCounts SimServer::connection_counts() const {
  return {impl_->open_count.load(), impl_->refused.load(), impl_->timed_out.load()};
}

SimServer::Exchange SimServer::exchange(std::string_view bytes) {
  Connection c;
  c.in.assign(bytes);
  Exchange e;
  e.closed = !impl_->consume(c, Clock::now(), e.why);
  if (!e.closed && impl_->dropping()) {
    e.closed = true;
    e.why = "fault injection: every connection dropped";
  }
  for (const auto& [due, answer] : c.pending) e.answers += answer;
  e.incomplete = e.closed ? 0 : c.in.size();
  return e;
}

std::vector<ReceivedTarget> SimServer::received_targets() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->targets;
}

}  // namespace gonio::sim
