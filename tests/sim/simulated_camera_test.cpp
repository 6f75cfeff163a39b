// gonio-sim's lamp and its camera over GigE Vision: the frame a client captures through Aravis
// is the scene at the simulated gantry's pose, lit as the simulated lamp is, through the sensor
// model.

#include "gonio/sim/simulated_camera.h"
#include "../rig_files.h"

#include <unistd.h>

#include <cmath>

#include <gtest/gtest.h>

#include "gonio/gpu/context.h"
#include "gonio/light/light.h"
#include "gonio/motion/gantry.h"
#include "gonio/sim/scene.h"
#include "gonio/sim/virtual_camera.h"

namespace gonio::sim {
namespace {

using gonio::test::sim_rig;

drivers::ModbusLightConfig lamp_config(const drivers::RigConfig& rig) {
  return {rig.light.unit, rig.light.switch_register, rig.light.intensity_register, rig.light.intensity_full_scale};
}

TEST(ModbusLight, SwitchesAndDimsTheSimulatedLamp) {
  drivers::RigConfig rig = sim_rig();
  SimServer server(rig, SimOptions{0, 50.0, ""});
  server.start();
  rig.connection.port = server.port();
  drivers::Gantry g(rig);
  g.connect();
  auto lamp = drivers::make_modbus_light(g.shared_link(), lamp_config(rig));
  EXPECT_EQ(lamp->state(), drivers::LightState::off);
  EXPECT_DOUBLE_EQ(lamp->intensity(), 1.0);
  EXPECT_EQ(server.lamp(), 0.0);
  lamp->on();
  EXPECT_EQ(server.lamp(), 1.0);
  lamp->set_intensity(0.25);
  EXPECT_NEAR(server.lamp(), 0.25, 1e-12);
  lamp->off();
  EXPECT_EQ(server.lamp(), 0.0);
  EXPECT_THROW(lamp->set_intensity(1.5), drivers::LightError);
  // A unit nobody answers for is refused when the lamp is made, by name.
  drivers::ModbusLightConfig wrong = lamp_config(rig);
  wrong.unit = 9;
  try {
    drivers::make_modbus_light(g.shared_link(), wrong);
    FAIL() << "made a lamp nobody answers for";
  } catch (const drivers::LightError& e) {
    EXPECT_NE(std::string(e.what()).find("the lamp on Modbus unit 9 does not answer"), std::string::npos) << e.what();
  }
}

// Counts the pixels of a frame off the sensor model's prediction for `radiance` by more than 5 sigma.
int outliers(const drivers::Frame& f, const std::vector<float>& radiance, double exposure) {
  SensorModel s;
  s.width = f.width;
  s.height = f.height;
  VirtualCamera model(s, {});
  model.set_exposure(exposure);
  const double k = (std::pow(2.0, s.bits) - 1) / s.full_well;
  int n = 0;
  for (std::size_t i = 0; i < radiance.size(); ++i) {
    const double mean = model.expected_counts(radiance[i]);
    const double electrons = (mean - s.black_level) / k;
    const double sigma = std::sqrt(k * k * (electrons + s.read_noise * s.read_noise) + 0.25);
    n += std::abs(f.pixels[i] - std::min(mean, 4095.0)) > 5 * sigma;
  }
  return n;
}

TEST(SimulatedCamera, FramesFollowTheGantrysPoseAndTheLamp) {
  try {
    gpu::GlContext::create();
  } catch (const gpu::GpuError& e) {
    GTEST_SKIP() << "no GL context: " << e.what();
  }
  drivers::RigConfig rig = sim_rig();
  SimServer server(rig, SimOptions{0, 100.0, ""});
  server.start();
  const SimConfig sim = SimConfig::load(std::string(GONIO_SOURCE_DIR) + "/config/sim.toml");
  SimulatedCamera camera(server, rig, sim, "GONIOS" + std::to_string(getpid()));
  rig.connection.port = server.port();
  drivers::Gantry g(rig);
  g.connect();
  g.home();
  auto lamp = drivers::make_modbus_light(g.shared_link(), lamp_config(rig));
  lamp->on();
  auto aravis = drivers::open_aravis_camera(camera.aravis_id());
  const int w = rig.camera.width, h = rig.camera.height;
  aravis->set_region({0, 0, w, h});
  aravis->set_format(drivers::PixelFormat::mono16);
  aravis->set_gain(0);
  const double exposure = 0.05;
  aravis->set_exposure(exposure);

  Scene scene(sim);  // the same scene, rendered here to compare with
  const drivers::GantryKinematics& k = g.kinematics();
  std::vector<float> previous;
  for (const auto& [cam, light] : {std::pair{Eigen::Vector3d(1, -0.3, 0.4), Eigen::Vector3d(0.6, 0.6, 0.8)},
                                   std::pair{Eigen::Vector3d(-0.4, 1, 0.7), Eigen::Vector3d(-1, -0.2, 0.5)}}) {
    g.move_to_view(k.camera_along(cam), k.light_along(light));
    const drivers::Frame f = aravis->capture(5.0);
    ASSERT_EQ(f.pixels.size(), static_cast<std::size_t>(w) * h);
    const std::vector<float> expected = scene.radiance(k.forward(g.position()), 1.0, w, h);
    int lit = 0;
    for (float r : expected) lit += r > 0.05f;
    EXPECT_GT(lit, 500);
    EXPECT_EQ(outliers(f, expected, exposure), 0);
    EXPECT_NE(expected, previous);  // a different view, and the frame followed it
    previous = expected;
  }
  // Half the lamp, then none: the frame is the scene at half radiance, then the dark frame.
  lamp->set_intensity(0.5);
  drivers::Frame f = aravis->capture(5.0);
  std::vector<float> half = scene.radiance(k.forward(g.position()), 0.5, w, h);
  EXPECT_EQ(outliers(f, half, exposure), 0);
  lamp->off();
  f = aravis->capture(5.0);
  EXPECT_EQ(outliers(f, std::vector<float>(half.size(), 0.0f), exposure), 0);
  double mean = 0;
  for (auto v : f.pixels) mean += v;
  EXPECT_NEAR(mean / f.pixels.size(), 64.0, 1.0);  // the black level
}

}  // namespace
}  // namespace gonio::sim
