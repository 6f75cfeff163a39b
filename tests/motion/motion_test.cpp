// Motion against gonio-sim over real Modbus TCP on loopback.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <numbers>
#include <random>
#include <thread>

#include <gtest/gtest.h>

#include "../rig_files.h"
#include "../test_support.h"
#include "gonio/motion/gantry.h"
#include "gonio/motion/safety.h"
#include "gonio/sim/sim_config.h"
#include "gonio/sim/sim_server.h"

namespace gonio::drivers {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
using gonio::test::Contains;
using gonio::test::minimal_axes;
using gonio::test::minimal_geometry;

using gonio::test::sim_rig;

// A simulator on a free port, fast, and a gantry connected to it.
struct Rig {
  RigConfig config = sim_rig();
  std::unique_ptr<sim::SimServer> server;
  std::unique_ptr<Gantry> gantry;
  explicit Rig(double time_scale = 50.0) {
    server = std::make_unique<sim::SimServer>(config, sim::SimOptions{0, time_scale, ""});
    server->start();
    config.connection.port = server->port();
    gantry = std::make_unique<Gantry>(config);
    gantry->connect();
  }
};

// A loopback port nothing listens on (until a test starts a server there); 0 if none was had.
int free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return 0;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t n = sizeof a;
  const bool ok = ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 &&
                  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n) == 0;
  ::close(fd);
  return ok ? ntohs(a.sin_port) : 0;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The simulator's settings are its own [sim] table: the drivers leave it unread, the simulator
// reads it as strictly as the drivers read the rest.
TEST(SimConfig, TheSimulatorReadsItsOwnTable) {
  const sim::SimConfig s = sim::SimConfig::load(std::string(GONIO_SOURCE_DIR) + "/config/sim.toml");
  EXPECT_NEAR(s.time_scale, 1.0, 1e-12);
  EXPECT_NEAR(s.camera_fov, 20 * kDeg, 1e-12);
  EXPECT_NEAR(s.lamp_intensity, 5.0, 1e-12);
  EXPECT_NEAR(s.following_error, 2 * kDeg, 1e-12);
  EXPECT_EQ(s.scene.mesh, "torus");
  EXPECT_EQ(s.scene.material->description(), "mixed");
  EXPECT_NEAR(s.scene.radius, 0.12, 1e-12);
  const std::string rig = minimal_geometry() + minimal_axes();
  const sim::SimConfig numbered =
      sim::SimConfig::parse(rig + "[sim.scene]\nmaterial = [0.3, -0.8, 0.8, 10]\n", "n.toml");
  EXPECT_EQ(numbered.scene.material->description(), "[0.3, -0.8, 0.8, 10]");
  EXPECT_EQ(numbered.scene.material->at(Eigen::Vector3d::UnitX()).one_lobe(),
            (std::array<double, 4>{0.3, -0.8, 0.8, 10}));
  EXPECT_NO_THROW(RigConfig::parse(rig + "[sim]\nwhatever = 1\n", "r.toml"));    // not the drivers' to judge
  EXPECT_TRUE(sim::SimConfig::parse(rig, "plain.toml").scene.mesh == "sphere");  // a real rig: defaults
  auto refusal = [&](const std::string& table) {
    try {
      sim::SimConfig::parse(rig + table, "s.toml");
    } catch (const base::ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_TRUE(Contains(refusal("[sim]\nwhatever = 1\n"), "sim.whatever: unknown key"));
  EXPECT_TRUE(
      Contains(refusal("[sim.scene]\nmaterial = \"velvet\"\n"), "sim.scene.material: 'velvet' is not clay, paint"));
  EXPECT_TRUE(Contains(refusal("[sim]\ntime_scale = 0\n"), "sim.time_scale: 0 is out of range"));
  // A mesh file that is not there is refused at load, not at the first capture.
  EXPECT_TRUE(Contains(refusal("[sim.scene]\nmesh = \"no-such-part.obj\"\n"),
                       "s.toml:41: sim.scene.mesh: 'no-such-part.obj' is neither sphere, torus nor a file"));
  const std::string here = std::string(GONIO_SOURCE_DIR) + "/config/sim.toml";  // a file (its format is the loader's)
  EXPECT_EQ(sim::SimConfig::parse(rig + "[sim.scene]\nmesh = \"" + here + "\"\n", "s.toml").scene.mesh, here);
  // Simulator settings where the drivers' keys are: refused there by name.
  try {
    RigConfig::parse(rig + "[scene]\nmesh = \"torus\"\n", "old.toml");
    FAIL() << "accepted a [scene] table outside [sim]";
  } catch (const base::ConfigError& e) {
    EXPECT_TRUE(Contains(e.what(), "scene: unknown key")) << e.what();
  }
}

// A [sim.scene] material no surface has is refused naming it; an off-mirror lobe is one.
TEST(SimConfig, RefusesAMaterialNoSurfaceHas) {
  const std::string geometry = minimal_geometry(), axes = minimal_axes();
  auto sim_refusal = [&](const std::string& material) {
    try {
      sim::SimConfig::parse(geometry + axes + "[sim.scene]\nmaterial = " + material + "\n", "s.toml");
    } catch (const base::ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  EXPECT_TRUE(Contains(sim_refusal("[0.3, -0.8, 0.8, -10]"), "sim.scene.material: N -10 must lie in (0, 10000]"));
  EXPECT_TRUE(Contains(sim_refusal("[1.5, -0.8, 0.8, 10]"), "sim.scene.material: rho_d 1.5 must lie in [0, 1]"));
  EXPECT_TRUE(Contains(sim_refusal("[0.3, -0.8, -0.8, 10]"), "sim.scene.material: c_z -0.8 must not be negative"));
  EXPECT_EQ(sim_refusal("[0.3, -1.17, 1.0, 9]"), "(no error)") << "an off-mirror lobe is a lobe";
}

TEST(SimServer, RefusesAnAxisOnItsControlUnit) {
  std::string axes = minimal_axes();
  axes.replace(axes.find("unit = 2\n"), 9, "unit = 100\n");
  const RigConfig rig = RigConfig::parse(minimal_geometry() + axes, "rig.toml");
  try {
    sim::SimServer server(rig, sim::SimOptions{});
    FAIL() << "served";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "simulated axis 'a1' is on unit 100, the simulator's control unit: give it another unit id");
  }
}

TEST(SimServer, RefusesAProfileOnItsFaultInjectionRegisters) {
  std::string axes = minimal_axes();
  axes.insert(axes.find("counts_per_degree"), "profile = \"p\"\n");
  const RigConfig rig = RigConfig::parse("[profiles.p]\nstatus = 33\n" + minimal_geometry() + axes, "rig.toml");
  try {
    sim::SimServer server(rig, sim::SimOptions{});
    FAIL() << "served";
  } catch (const std::runtime_error& e) {
    EXPECT_TRUE(Contains(e.what(), "axis 'a0': profile 'p' uses registers 32-34")) << e.what();
  }
}

TEST(Kinematics, InverseUndoesForwardEverywhere) {
  for (double side : {0.0, 0.04}) {
    RigConfig c = sim_rig();
    c.camera_pivot_height = 0.05;
    c.light_pivot_height = -0.03;
    c.camera_side_offset = side;
    c.light_side_offset = -0.9 * side;
    const GantryKinematics k(c);
    std::mt19937_64 rng(9);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    double worst = 0.0;
    for (int i = 0; i < 5000; ++i) {
      Joints j;
      for (AxisRole r :
           {AxisRole::turntable, AxisRole::camera_elevation, AxisRole::light_azimuth, AxisRole::light_elevation}) {
        const AxisConfig& a = c.axis(r);
        j[r] = a.soft_min + (a.soft_max - a.soft_min) * u(rng);
      }
      const RigPose pose = k.forward(j);
      const auto back = k.inverse(pose.camera_in_object, pose.light_in_object, j);
      ASSERT_TRUE(std::holds_alternative<Joints>(back)) << std::get<std::string>(back);
      const Joints& b = std::get<Joints>(back);
      for (AxisRole r :
           {AxisRole::turntable, AxisRole::camera_elevation, AxisRole::light_azimuth, AxisRole::light_elevation})
        worst = std::max(worst, std::abs(b[r] - j[r]));
    }
    EXPECT_LT(worst, 1e-9) << "side offset " << side;
    // The mount sits beside the arm: at tilt 0 and turn 0 the camera is off the world's xz plane.
    EXPECT_NEAR(k.forward({}).camera_in_object.y(), side, 1e-12);
    // A position the camera arm cannot reach says why.
    const auto no = k.inverse({0.3, 0.0, 0.0}, {0.0, 0.6, 0.0});
    ASSERT_TRUE(std::holds_alternative<std::string>(no));
    EXPECT_TRUE(Contains(std::get<std::string>(no), "the camera position lies 0.30")) << std::get<std::string>(no);
    // Directions from the planner land on the arms' reach, a sphere about each pivot.
    const Eigen::Vector3d p = k.camera_along(Eigen::Vector3d(1, 2, 0.5));
    EXPECT_NEAR((p - Eigen::Vector3d(0, 0, c.camera_pivot_height)).norm(), std::hypot(c.camera_radius, side), 1e-12);
    EXPECT_TRUE(std::holds_alternative<Joints>(k.inverse(p, k.light_along(Eigen::Vector3d(-1, 0.3, 0.4)))));
  }
  // Closer to the turntable's axis than the mount's side offset, no turn brings the camera there.
  RigConfig c = sim_rig();
  c.camera_side_offset = 0.04;
  const auto near_axis = GantryKinematics(c).inverse({0.01, 0.0, 0.6}, {0.0, 0.6, 0.0});
  ASSERT_TRUE(std::holds_alternative<std::string>(near_axis));
  EXPECT_TRUE(
      Contains(std::get<std::string>(near_axis),
               "the camera position lies 0.0100 m from the turntable's axis; its mount sits 0.0400 m beside the arm"));
}

// It keeps its geometry: what becomes of the configuration it was made from changes nothing.
TEST(Kinematics, OutlivesTheConfigurationItWasMadeFrom) {
  const RigConfig original = sim_rig();
  const GantryKinematics reference(original);
  auto config = std::make_unique<RigConfig>(original);
  const GantryKinematics k(*config);
  config->camera_radius = 5.0;
  config->light_pivot_height = 1.0;
  config->axes.clear();
  config.reset();
  const GantryKinematics from_temporary(sim_rig());
  const Joints j{200 * kDeg, 30 * kDeg, -150 * kDeg, 60 * kDeg};
  const Eigen::Vector3d camera = reference.forward(j).camera_in_object, light = reference.forward(j).light_in_object;
  for (const GantryKinematics* other : {&k, &from_temporary}) {
    EXPECT_EQ(other->forward(j).camera_in_object, camera);
    EXPECT_EQ(other->forward(j).light_in_object, light);
    // The turntable's and the light azimuth's soft limits choose among equivalent turns.
    const auto back = other->inverse(camera, light, {});
    ASSERT_TRUE(std::holds_alternative<Joints>(back)) << std::get<std::string>(back);
    EXPECT_EQ(std::get<Joints>(back), std::get<Joints>(reference.inverse(camera, light, {})));
  }
}

TEST(Safety, NamesTheAxisAndTheLimitOrTheSeparation) {
  const RigConfig rig = sim_rig();
  const GantryKinematics k(rig);
  const Joints safe{0.0, 30 * kDeg, 90 * kDeg, 30 * kDeg};
  EXPECT_EQ(why_unsafe(rig, k, safe), "");
  Joints j = safe;
  j.camera_elevation = 90 * kDeg;
  EXPECT_EQ(why_unsafe(rig, k, j), "camera_arm would go to 90 deg, beyond the soft limits [-10, 85] deg");
  j = safe;
  j.light_azimuth = -171 * kDeg;
  EXPECT_EQ(why_unsafe(rig, k, j), "light_turn would go to -171 deg, beyond the soft limits [-170, 170] deg");
  j = safe;
  j.turntable = NAN;
  EXPECT_EQ(why_unsafe(rig, k, j), "turntable: target is not a finite number");
  j.turntable = INFINITY;
  EXPECT_EQ(why_unsafe(rig, k, j), "turntable: target is not a finite number");
  j = safe;
  j.light_azimuth = 0.0;  // over the camera's arm, 4 deg above the camera
  j.light_elevation = 34 * kDeg;
  EXPECT_EQ(why_unsafe(rig, k, j), "the arms would be 4 deg apart, less than the minimum 8 deg");
  j.light_elevation = 38.01 * kDeg;
  EXPECT_EQ(why_unsafe(rig, k, j), "");
  // The soft limits themselves are within them.
  for (const AxisConfig& a : rig.axes) {
    EXPECT_EQ(why_beyond_soft_limits(a, a.soft_min), "") << a.name;
    EXPECT_EQ(why_beyond_soft_limits(a, a.soft_max), "") << a.name;
    EXPECT_NE(why_beyond_soft_limits(a, std::nextafter(a.soft_max, INFINITY)), "") << a.name;
  }
}

TEST(Gantry, HomesAndReachesPlannedViews) {
  Rig rig;
  Gantry& g = *rig.gantry;
  EXPECT_TRUE(Contains(g.why_unsafe({}), "not homed"));
  g.home();
  const Joints home = g.position();
  for (auto* a : g.axes()) {
    EXPECT_EQ(a->state(), AxisState::ready) << a->name();
    EXPECT_NEAR(home[a->config().role], a->config().home_position, a->config().tolerance) << a->name();
  }
  const GantryKinematics& k = g.kinematics();
  for (const auto& [cam, light] : {std::pair{Eigen::Vector3d(1, 0.2, 0.3), Eigen::Vector3d(0.7, 0.8, 0.6)},
                                   std::pair{Eigen::Vector3d(-0.3, 1, 0.1), Eigen::Vector3d(-1, 0.5, 0.9)},
                                   std::pair{Eigen::Vector3d(0.2, -1, 0.6), Eigen::Vector3d(0.9, -0.4, 0.2)}}) {
    const Eigen::Vector3d c = k.camera_along(cam), l = k.light_along(light);
    g.move_to_view(c, l);
    const RigPose at = k.forward(g.position());
    EXPECT_LT((at.camera_in_object - c).norm(), 0.6 * 0.02 * kDeg * 3);
    EXPECT_LT((at.light_in_object - l).norm(), 0.65 * 0.02 * kDeg * 3);
  }
}

TEST(Gantry, RefusesUnsafeMovesWithNothingSent) {
  Rig rig;
  Gantry& g = *rig.gantry;
  g.home();
  const std::size_t sent = rig.server->received_targets().size();
  Joints j = g.position();
  j.camera_elevation = 95 * kDeg;
  try {
    g.move_to(j);
    FAIL() << "moved";
  } catch (const AxisFault& e) {
    EXPECT_TRUE(Contains(e.what(), "move refused: camera_arm would go to 95 deg, beyond the soft limits [-10, 85] deg"))
        << e.what();
  }
  // A ready gantry refuses what the pure check refuses, in its words; so does the axis itself,
  // the last guard before the wire.
  EXPECT_EQ(g.why_unsafe(j), why_unsafe(rig.config, g.kinematics(), j));
  try {
    g.axis(AxisRole::camera_elevation).start_move(j.camera_elevation);
    FAIL() << "moved";
  } catch (const AxisFault& e) {
    EXPECT_STREQ(e.what(), "camera_arm would go to 95 deg, beyond the soft limits [-10, 85] deg");
  }
  j = g.position();
  j.light_azimuth = j.turntable;  // light over the camera: the arms collide
  j.light_elevation = j.camera_elevation;
  try {
    g.move_to(j);
    FAIL() << "moved";
  } catch (const AxisFault& e) {
    EXPECT_TRUE(Contains(e.what(), "less than the minimum 8 deg"));
  }
  try {
    g.move_to_view({0.1, 0, 0}, {0, 0.65, 0});
    FAIL() << "moved";
  } catch (const AxisFault& e) {
    EXPECT_TRUE(Contains(e.what(), "unreachable: the camera position lies"));
  }
  j = g.position();
  j.turntable = NAN;
  EXPECT_THROW(g.move_to(j), AxisFault);
  EXPECT_EQ(rig.server->received_targets().size(), sent);
}

TEST(Gantry, EstopLatchesUntilCleared) {
  Rig rig;
  Gantry& g = *rig.gantry;
  g.home();
  g.estop();
  EXPECT_TRUE(g.estopped());
  for (auto* a : g.axes()) EXPECT_EQ(a->state(), AxisState::estopped);
  Joints j = g.position();
  j.turntable += 10 * kDeg;
  EXPECT_THROW(g.move_to(j), AxisFault);
  // The latch lives in the drives: a second client finds the rig e-stopped too.
  Gantry other(rig.config);
  other.connect();
  EXPECT_TRUE(other.estopped());
  EXPECT_TRUE(Contains(other.why_unsafe(j), "e-stopped"));
  g.clear();
  EXPECT_FALSE(g.estopped());
  g.move_to(j);
  EXPECT_NEAR(g.position().turntable, j.turntable, rig.config.axis(AxisRole::turntable).tolerance);
}

// The example rig's turntable speaks IAI's ROBO Cylinder layout (config/example-rig.toml): no
// start bit (the target write starts the move), no stop bit, a 16-bit acceleration in 0.01 G,
// an in-position band register. gonio-sim lays its registers out the same way.
TEST(Gantry, DrivesARealControllersRegisterLayout) {
  RigConfig config = RigConfig::load(std::string(GONIO_SOURCE_DIR) + "/config/example-rig.toml");
  config.connection = Connection{};
  sim::SimServer server(config, sim::SimOptions{0, 50.0, ""});
  server.start();
  config.connection.port = server.port();
  Gantry g(config);
  g.connect();
  g.home();
  ModbusAxis& table = g.axis(AxisRole::turntable);
  ASSERT_EQ(table.state(), AxisState::ready);
  auto regs = [&](int address, int n) {
    std::vector<std::uint16_t> r(n);
    g.link().read(1, address, n, r.data());
    return r;
  };
  std::uint16_t status = regs(0x9005, 1)[0];
  EXPECT_TRUE(status & (1u << 4)) << "HEND";
  EXPECT_TRUE(status & (1u << 12)) << "SV";

  Joints j = g.position();
  j.turntable = 123.45 * kDeg;
  g.move_to(j);
  EXPECT_NEAR(g.position().turntable, j.turntable, table.config().tolerance);
  auto pnow = regs(0x9000, 2);
  EXPECT_EQ((pnow[0] << 16) | pnow[1], 12345u) << "PNOW in 0.01 deg, high word first";
  auto vcmd = regs(0x9904, 2), inp = regs(0x9902, 2);
  EXPECT_EQ((vcmd[0] << 16) | vcmd[1], 3000u) << "VCMD: 30 deg/s in 0.01 deg/s";
  EXPECT_EQ(regs(0x9906, 1)[0], 2u) << "ACMD: 196 deg/s^2 rounded down to 0.01 G steps";
  EXPECT_EQ((inp[0] << 16) | inp[1], 1u) << "INP: the 0.01 deg tolerance";
  EXPECT_FALSE(regs(0x0D00, 1)[0] & (1u << 3)) << "no CSTR was needed";

  // Without a stop bit a stop pauses, resets and releases: the remaining travel is dropped.
  table.start_move(300 * kDeg);
  for (int i = 0; i < 100000 && table.read().position < 130 * kDeg; ++i) {
  }
  table.stop();
  const double stopped = table.read().position;
  EXPECT_GE(stopped, 130 * kDeg) << "the move never got under way";
  EXPECT_LT(stopped, 290 * kDeg);
  for (int i = 0; i < 200; ++i) EXPECT_NEAR(table.read().position, stopped, 1e-9);  // ~0.5 s simulated
  EXPECT_EQ(table.state(), AxisState::ready);

  g.estop();
  EXPECT_TRUE(regs(0x0D00, 1)[0] & (1u << 5)) << "STP held in DRG1";
  EXPECT_TRUE(regs(0x9005, 1)[0] & (1u << 5)) << "pause status in DSS1";
  EXPECT_THROW(g.move_to(j), AxisFault);
  g.clear();
  j.turntable = -20 * kDeg;
  g.move_to(j);
  EXPECT_NEAR(g.position().turntable, j.turntable, table.config().tolerance);
}

TEST(Gantry, EstopFromAnotherThreadHaltsAMoveInProgress) {
  Rig rig(1.0);  // real time: the move takes seconds
  Gantry& g = *rig.gantry;
  g.home();
  const std::size_t before = rig.server->received_targets().size();
  Joints far = g.position();
  far.turntable += 120 * kDeg;  // 2.5 s
  std::string error;
  std::thread mover([&] {
    try {
      g.move_to(far);
    } catch (const AxisFault& e) {
      error = e.what();
    }
  });
  // Once the targets are on the wire, the move is under way (bounded, should the move not start).
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (rig.server->received_targets().size() < before + 4 && std::chrono::steady_clock::now() < give_up)
    std::this_thread::yield();
  EXPECT_GE(rig.server->received_targets().size(), before + 4) << "the move never started";
  g.estop();
  mover.join();
  EXPECT_TRUE(Contains(error, "e-stop")) << error;
  EXPECT_LT(g.position().turntable, 100 * kDeg);
  for (auto* a : g.axes()) EXPECT_EQ(a->state(), AxisState::estopped) << a->name();
  g.clear();
  EXPECT_EQ(g.axis(AxisRole::turntable).state(), AxisState::ready);
}

// A rig on a loopback port nothing listens on yet, reconnecting slowly: a first retry after
// 0.4 s, five retries (12.4 s of back-off in all).
RigConfig slow_to_reconnect_rig() {
  RigConfig config = sim_rig();
  config.connection.port = free_port();
  config.connection.reconnect_backoff = 0.4;
  config.connection.reconnect_attempts = 5;
  return config;
}

// An e-stop while another thread reconnects: that thread sleeps out its back-off without holding
// the link, so the e-stop neither waits for the back-off nor goes through one of its own.
TEST(Gantry, EstopDoesNotWaitForAReconnectsBackoff) {
  const RigConfig config = slow_to_reconnect_rig();
  ASSERT_GT(config.connection.port, 0);
  Gantry g(config);
  std::string error;
  std::atomic<bool> connect_returned{false};
  std::thread connector([&] {
    try {
      g.connect();
    } catch (const std::exception& e) {
      error = e.what();
    }
    connect_returned = true;
  });
  // Its first attempt is refused: it backs off now, 0.4 s (bounded, should it never try).
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (g.link().failed_attempts() == 0 && std::chrono::steady_clock::now() < give_up) std::this_thread::yield();
  EXPECT_EQ(g.link().failed_attempts(), 1);
  sim::SimServer server(config, sim::SimOptions{config.connection.port, 50.0, ""});
  server.start();
  const auto t0 = std::chrono::steady_clock::now();
  g.estop();
  const double latency = seconds_since(t0);
  const bool measured_during_backoff = !connect_returned;
  connector.join();
  EXPECT_LT(latency, 0.2) << "the e-stop waited for the reconnect's back-off";
  EXPECT_TRUE(measured_during_backoff) << "the connect had ended before the e-stop: nothing was measured";
  EXPECT_EQ(error, "");
  // The reconnecting thread found the link connected (by the e-stop) and took the latch over.
  EXPECT_EQ(g.link().failed_attempts(), 1);
  EXPECT_TRUE(g.estopped());
  for (auto* a : g.axes()) EXPECT_EQ(a->state(), AxisState::estopped) << a->name();
  // The latch lives in the drives.
  Gantry other(config);
  other.connect();
  EXPECT_TRUE(other.estopped());
  RecordProperty("estop_ms", std::to_string(latency * 1e3));
}

// With nothing to talk to, an e-stop makes one connection attempt per write and no back-off;
// it latches in the gantry, and the next connect passes the latch on to the drives.
TEST(Gantry, EstopWithTheLinkDownLatchesAndReachesTheDrivesOnConnect) {
  const RigConfig config = slow_to_reconnect_rig();
  ASSERT_GT(config.connection.port, 0);
  Gantry g(config);
  const auto t0 = std::chrono::steady_clock::now();
  g.estop();
  const double latency = seconds_since(t0);
  EXPECT_LT(latency, 0.2) << "a single back-off is 0.4 s";
  EXPECT_GT(g.link().failed_attempts(), 0);
  EXPECT_FALSE(g.link().connected());
  EXPECT_TRUE(g.estopped());
  for (auto* a : g.axes()) EXPECT_EQ(a->state(), AxisState::estopped) << a->name();
  sim::SimServer server(config, sim::SimOptions{config.connection.port, 50.0, ""});
  server.start();
  g.connect();
  Gantry other(config);
  other.connect();
  EXPECT_TRUE(other.estopped()) << "the latch never reached the drives";
  g.clear();
  EXPECT_FALSE(g.estopped());
  RecordProperty("estop_ms", std::to_string(latency * 1e3));
}

TEST(Gantry, ReportsStallAndDriveFaultsAsFaults) {
  Rig rig;
  Gantry& g = *rig.gantry;
  g.home();
  rig.server->stall("turntable", true);
  Joints j = g.position();
  j.turntable += 30 * kDeg;
  try {
    g.move_to(j);
    FAIL() << "moved";
  } catch (const AxisFault& e) {
    EXPECT_TRUE(Contains(e.what(), "axis 'turntable': drive fault 1"));
  }
  EXPECT_EQ(g.axis(AxisRole::turntable).state(), AxisState::fault);
  rig.server->stall("turntable", false);
  g.clear();
  EXPECT_EQ(g.axis(AxisRole::turntable).state(), AxisState::ready);
  rig.server->drive_fault("light_arm", 7);
  EXPECT_THROW(g.position(), AxisFault);
  EXPECT_EQ(g.axis(AxisRole::light_elevation).state(), AxisState::fault);
  EXPECT_TRUE(Contains(g.axis(AxisRole::light_elevation).fault_message(), "drive fault 2"));
}

TEST(Gantry, ReportsALimitSwitchAndTakesInjectionsOverTheWire) {
  Rig rig;
  Gantry& g = *rig.gantry;
  g.home();
  rig.server->hit_limit("camera_arm", true);
  EXPECT_THROW(g.position(), AxisFault);
  EXPECT_TRUE(Contains(g.axis(AxisRole::camera_elevation).fault_message(), "drive fault 3 (limit switch)"));
  // The same injections through the sim's control registers, by any Modbus client.
  const std::uint16_t fault = 5;
  g.link().write(g.axis(AxisRole::turntable).config().unit, 33, 1, &fault);
  EXPECT_THROW(g.axis(AxisRole::turntable).read(), AxisFault);
  EXPECT_TRUE(Contains(g.axis(AxisRole::turntable).fault_message(), "drive fault 2"));
  // The camera fails (each capture times out) and recovers by register 3.
  const std::uint16_t on = 1, off = 0;
  g.link().write(sim::SimServer::kControlUnit, 3, 1, &on);
  EXPECT_TRUE(rig.server->camera_failed());
  g.link().write(sim::SimServer::kControlUnit, 3, 1, &off);
  EXPECT_FALSE(rig.server->camera_failed());
  const std::uint16_t hang_ms = 600;
  g.link().write(sim::SimServer::kControlUnit, 1, 1, &hang_ms);
  EXPECT_THROW(g.axis(AxisRole::light_azimuth).read(), LinkError);
}

// After a limit switch trips: a clear resets the drive's fault but the switch stays pressed;
// only motion away from it is allowed (a move or homing towards it is refused, nothing sent),
// and once the axis is off the switch everything is allowed again.
TEST(Gantry, RecoversFromATrippedLimitSwitchByMovingAwayFromIt) {
  Rig rig;
  Gantry& g = *rig.gantry;
  g.home();
  ModbusAxis& cam = g.axis(AxisRole::camera_elevation);
  rig.server->hit_limit("camera_arm", true);
  EXPECT_THROW(g.position(), AxisFault);
  EXPECT_THROW(g.home(), AxisFault);  // in fault: clear first
  g.clear();
  EXPECT_EQ(cam.state(), AxisState::ready);
  EXPECT_TRUE(cam.read().limit_high);
  const std::size_t sent = rig.server->received_targets().size();
  Joints j = g.position();
  j.camera_elevation = 20 * kDeg;
  try {
    g.move_to(j);
    FAIL() << "moved towards the pressed switch";
  } catch (const AxisFault& e) {
    EXPECT_STREQ(e.what(),
                 "move refused: axis 'camera_arm': the high limit switch is pressed: 20 deg is towards it from 0 deg; "
                 "only motion away from it (below 0 deg) is allowed until the switch is released");
  }
  EXPECT_THROW(cam.start_move(20 * kDeg), AxisFault);
  EXPECT_EQ(rig.server->received_targets().size(), sent);
  EXPECT_EQ(cam.state(), AxisState::ready);
  // Away from it: allowed, and the drive releases the switch.
  j.camera_elevation = -5 * kDeg;
  ASSERT_NO_THROW(g.move_to(j));
  EXPECT_FALSE(cam.read().limit_high);
  j.camera_elevation = 30 * kDeg;
  ASSERT_NO_THROW(g.move_to(j));
  EXPECT_NEAR(g.position().camera_elevation, 30 * kDeg, cam.config().tolerance);

  // The low switch of the light arm, above its home: homing would run into it and is refused;
  // a move up releases it, then homing works.
  j = g.position();
  j.light_elevation = 60 * kDeg;
  ASSERT_NO_THROW(g.move_to(j));
  rig.server->hit_limit("light_arm", false);
  EXPECT_THROW(g.position(), AxisFault);
  g.clear();
  try {
    g.home();
    FAIL() << "homed towards the pressed switch";
  } catch (const AxisFault& e) {
    EXPECT_STREQ(e.what(),
                 "homing refused: axis 'light_arm': the low limit switch is pressed: 45 deg is towards it from 60 deg; "
                 "only motion away from it (above 60 deg) is allowed until the switch is released");
  }
  j.light_elevation = 70 * kDeg;
  ASSERT_NO_THROW(g.move_to(j));
  ASSERT_NO_THROW(g.home());
  EXPECT_NEAR(g.position().light_elevation, 45 * kDeg, g.axis(AxisRole::light_elevation).config().tolerance);
}

// The simulated drive itself refuses a move into its pressed switch (whoever commands it).
TEST(SimServer, RefusesMotionIntoAPressedLimitSwitch) {
  Rig rig;
  Gantry& g = *rig.gantry;
  g.home();
  rig.server->hit_limit("camera_arm", true);
  g.clear();
  ModbusAxis& cam = g.axis(AxisRole::camera_elevation);
  // Past the gantry's guard, straight to the registers: target up, then a start edge.
  const RegisterProfile& p = cam.config().profile;
  std::uint16_t regs[2];
  p.encode(cam.counts(10 * kDeg), regs);
  g.link().write(cam.config().unit, p.target_position, 2, regs);
  for (std::uint16_t w : {p.enable, static_cast<std::uint16_t>(p.enable | p.start)})
    g.link().write(cam.config().unit, p.control, 1, &w);
  EXPECT_THROW(cam.read(), AxisFault);
  EXPECT_TRUE(Contains(cam.fault_message(), "drive fault 3 (limit switch)"));
  EXPECT_NEAR(rig.server->joints().camera_elevation, 0.0, 1e-9);
}

TEST(Gantry, ReconnectsAfterADroppedConnection) {
  Rig rig;
  Gantry& g = *rig.gantry;
  g.home();
  const Joints before = g.position();
  rig.server->drop_connections();
  // The request that meets the dropped socket is made again on a new connection: none fails.
  Joints after;
  for (int i = 0; i < 200 && g.link().reconnections() == 0; ++i) EXPECT_NO_THROW(after = g.position());
  EXPECT_EQ(g.link().reconnections(), 1);
  EXPECT_NEAR(after.turntable, before.turntable, 1e-9);
  // A peer that hangs is not asked twice: that stays a fault, quickly (DetectsAHungServerByTimeout).
}

// gonio-sim closes a connection silent for its idle timeout, as drives do; the next request finds
// it closed and is made again on a new connection, without failing.
TEST(Gantry, CarriesOnWhenTheSimulatorClosesAnIdleConnection) {
  RigConfig config = sim_rig();
  sim::SimOptions o{0, 50.0, ""};
  o.idle_timeout = 0.2;
  sim::SimServer server(config, o);
  server.start();
  config.connection.port = server.port();
  Gantry g(config);
  g.connect();
  ASSERT_EQ(server.connection_counts().open, 1);
  // The server's own count says when it has closed the connection (within a second at most).
  const auto t0 = std::chrono::steady_clock::now();
  while (server.connection_counts().open > 0 && seconds_since(t0) < 2.0) std::this_thread::yield();
  ASSERT_EQ(server.connection_counts().open, 0);
  EXPECT_GE(seconds_since(t0), 0.15);
  EXPECT_EQ(server.connection_counts().timed_out, 1);
  EXPECT_NO_THROW(g.position());
  EXPECT_EQ(g.link().reconnections(), 1);
  EXPECT_EQ(server.connection_counts().open, 1);
}

TEST(Gantry, DetectsAHungServerByTimeout) {
  Rig rig;
  Gantry& g = *rig.gantry;
  g.home();
  rig.server->hang_for(1.0);
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_THROW(g.position(), LinkError);
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(waited, 0.9);  // the 200 ms timeout, not the hang
}

// A query (connecting, `gonio rig status`) is asked once more after a timeout, on a fresh
// connection; a read that watches a move is not. A peer silent for 150 ms fails the read and
// costs the query one timeout (200 ms); one that stays silent fails the query after two.
TEST(Gantry, AQueryIsAskedAgainAfterATimeoutAReadIsNot) {
  Rig rig;
  ModbusAxis& table = rig.gantry->axis(AxisRole::turntable);
  rig.server->hang_for(0.15);
  EXPECT_THROW(table.read(), LinkTimeout);
  rig.server->hang_for(0.15);
  const int reconnections = rig.gantry->link().reconnections();
  auto t0 = std::chrono::steady_clock::now();
  EXPECT_NO_THROW(table.read(ModbusAxis::Retry::after_timeout));
  EXPECT_GE(seconds_since(t0), 0.2);
  EXPECT_LT(seconds_since(t0), 0.35);
  EXPECT_EQ(rig.gantry->link().reconnections(), reconnections + 2);  // the attempt that timed out, then the retry
  rig.server->hang_for(2.0);
  t0 = std::chrono::steady_clock::now();
  EXPECT_THROW(table.read(ModbusAxis::Retry::after_timeout), LinkTimeout);
  EXPECT_GE(seconds_since(t0), 0.4);
  EXPECT_LT(seconds_since(t0), 0.6);
  rig.server->hang_for(0.0);
  // An exception answer is an answer: not asked again.
  std::uint16_t r = 0;
  t0 = std::chrono::steady_clock::now();
  EXPECT_THROW(rig.gantry->link().query(9, 0, 1, &r), LinkError);
  EXPECT_LT(seconds_since(t0), 0.1);
}

TEST(Gantry, MoveTimeIsTheSlowestAxisTrapezoid) {
  const Gantry g(sim_rig());
  Joints a, b;
  b.turntable = 90 * kDeg;         // 60 deg/s, 120 deg/s^2: 1.5 s + 0.5 s
  b.camera_elevation = 10 * kDeg;  // 30 deg/s, 60 deg/s^2: short, triangular
  EXPECT_NEAR(g.move_time(a, b), 2.0, 1e-9);
  b.turntable = 0.0;
  EXPECT_NEAR(g.move_time(a, b), 2.0 * std::sqrt(10.0 / 60.0), 1e-9);
}

// 100,000 random commands, garbage included: nothing beyond a soft limit reaches the wire and
// nothing crashes.
TEST(Gantry, NoRandomCommandLeavesTheSoftLimits) {
  Rig rig(2000.0);
  Gantry& g = *rig.gantry;
  g.home();
  std::mt19937_64 rng(1234);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  auto wild = [&](const AxisConfig& a) -> double {
    switch (rng() % 6) {
      case 0:
        return NAN;
      case 1:
        return (u(rng) < 0.5 ? -1 : 1) * 1e300;
      case 2:
        return a.soft_max + u(rng);  // just beyond
      case 3:
        return a.soft_min - u(rng);
      default:
        return a.soft_min + (a.soft_max - a.soft_min) * u(rng);
    }
  };
  int moved = 0, refused = 0, faults = 0;
  Joints at = g.position();  // where the last successful move went
  for (int i = 0; i < 100000; ++i) {
    const int kind = static_cast<int>(rng() % 100);
    try {
      if (kind < 3) {
        Joints j = at;
        for (auto* a : g.axes())
          j[a->config().role] = a->config().soft_min + (a->config().soft_max - a->config().soft_min) * u(rng);
        g.move_to(j);
        at = j;
        ++moved;
      } else if (kind < 4) {
        g.estop();
      } else if (kind < 6) {
        g.clear();
      } else {
        Joints j = at;
        for (auto* a : g.axes())
          if (rng() % 2) j[a->config().role] = wild(a->config());
        if (!g.why_unsafe(j).empty()) {
          ++refused;
          EXPECT_THROW(g.move_to(j), AxisFault);
        } else {
          g.move_to(j);
          at = j;
          ++moved;
        }
      }
    } catch (const AxisFault&) {
      ++faults;
    }
  }
  EXPECT_GT(moved, 1000);
  EXPECT_GT(refused, 50000);
  for (const auto& t : rig.server->received_targets()) {
    const AxisConfig* a = nullptr;
    for (const auto& c : rig.config.axes)
      if (c.unit == t.unit) a = &c;
    ASSERT_NE(a, nullptr);
    const double r = static_cast<double>(t.counts) / a->counts_per_radian;
    EXPECT_GE(r, a->soft_min - 1e-9) << a->name;
    EXPECT_LE(r, a->soft_max + 1e-9) << a->name;
  }
  RecordProperty("moved", moved);
  RecordProperty("refused", refused);
  RecordProperty("faults", faults);
}

}  // namespace
}  // namespace gonio::drivers
