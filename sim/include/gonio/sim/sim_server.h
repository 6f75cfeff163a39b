#pragma once
// gonio-sim: the simulated gantry as a real Modbus TCP server on loopback. Every axis of the rig
// configuration is one unit id speaking that axis's register profile (docs/drivers.md), with
// trapezoidal motion, homing, limit switches and drive faults; faults can be injected at run
// time, in process or over Modbus (sim/README.md). A [light] with driver = "modbus" is simulated
// on its unit too: the switch and intensity registers of the configuration.
//
// One thread serves every connection through poll(2), each with its own receive buffer framed
// by the MBAP header, so a client that sends slowly, or half a request, delays no other; a
// flood of clients beyond max_connections is closed on arrival.

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "gonio/device/rig_config.h"
#include "gonio/motion/kinematics.h"

namespace gonio::sim {

struct SimOptions {
  int port = 0;                     // 0: pick a free one (see port())
  double time_scale = 1.0;          // simulated seconds per wall-clock second
  std::string target_log;           // if set, every target received is appended here, one per line
  double following_error = 0.0349;  // radians of lag at which a drive reports a stall (SimConfig's)
  // Connections beyond this many are accepted and closed at once (logged), so that a flood of
  // clients costs the ones being served nothing.
  int max_connections = 256;
  // A connection silent for idle_timeout seconds is closed, as drives do (the drivers
  // reconnect); one that leaves a request incomplete for request_timeout seconds too.
  double idle_timeout = 60.0;
  double request_timeout = 1.0;
};

// One target register write as received: which unit, the value in counts.
struct ReceivedTarget {
  int unit;
  std::int64_t counts;
};

class SimServer {
 public:
  // Listens on 127.0.0.1 before returning, so port() is ready to connect to. Throws
  // std::runtime_error if the port cannot be bound.
  SimServer(const drivers::RigConfig& rig, SimOptions options);
  ~SimServer();
  SimServer(const SimServer&) = delete;
  SimServer& operator=(const SimServer&) = delete;

  int port() const;
  void start();  // serves on a thread of its own
  void run();    // serves on the calling thread until stop()
  void stop();

  // Fault injection. Axis names as in the configuration.
  void drop_connections();                            // closes every client connection once
  void hang_for(double seconds);                      // receives but answers nothing for a while
  void set_reply_delay(double seconds);               // answers late
  void stall(const std::string& axis, bool stalled);  // the motor stops following: following error
  // A drive fault (code 2); code 0 makes the drive healthy again: no fault, no switch pressed.
  void drive_fault(const std::string& axis, int code);
  // Presses a limit switch where the axis stands (fault 3). A fault reset clears the fault but
  // not the switch: the drive then refuses motion towards it (fault 3 again) and releases it
  // once the axis has moved away, inside its end stop (5 deg beyond the soft limit). A real
  // trip is the same, at the end stop.
  void hit_limit(const std::string& axis, bool high);
  // The Modbus lamp fails (its unit answers with a device failure) or works again.
  void lamp_fault(bool failed);
  // The simulated camera stops delivering frames (each capture times out) or delivers again.
  void camera_fault(bool failed);
  bool camera_failed() const;

  // Exactly the targets the drives accepted: every write that changed a target register,
  // whatever function code carried it; a refused request (an exception answer) is not one.
  std::vector<ReceivedTarget> received_targets() const;

  // Connections open now, and those refused (beyond max_connections) or closed for a timeout
  // since construction. Readable from any thread.
  struct ConnectionCounts {
    int open = 0;
    long refused = 0, timed_out = 0;
  };
  ConnectionCounts connection_counts() const;

  // One connection's byte stream answered as a socket's would be, without one (the fuzz target,
  // tests): the answers in order, at once (an injected reply delay is not waited for); whether
  // the server would close the connection, and why; how many bytes of an incomplete request it
  // would keep waiting for.
  struct Exchange {
    std::string answers;
    bool closed = false;
    std::string why;
    std::size_t incomplete = 0;
  };
  Exchange exchange(std::string_view bytes);

  // The gantry's joints now (the motion advanced to this moment), for the simulated camera.
  drivers::Joints joints();
  // The lamp's output, 0 (off) ... 1: the simulated Modbus lamp where [light] driver = "modbus",
  // otherwise always 1.
  double lamp() const;

  // Sim control unit id (an axis configured on it is refused): holding registers 0 = drop connections (write 1), 1 =
  // hang for N ms, 2 = reply delay in ms, 3 = camera fault (1: every capture times out, 0: frames again). Per axis
  // unit: 32 = stall (0/1), 33 = drive fault code, 34 = limit switch (1 low, 2 high).
  static constexpr int kControlUnit = 100;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gonio::sim
