// The rig file read strictly: every value in SI units, every problem named with its line and key.

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "../rig_files.h"
#include "../test_support.h"
#include "gonio/base/errors.h"
#include "gonio/device/register_profile.h"
#include "gonio/device/rig_config.h"

namespace gonio::drivers {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
using gonio::test::Contains;
using gonio::test::minimal_axes;
using gonio::test::minimal_geometry;

using gonio::test::sim_rig;

TEST(RigConfig, LoadsTheSimulatedRigInSiUnits) {
  const RigConfig c = sim_rig();
  EXPECT_EQ(c.axes.size(), 4u);
  EXPECT_NEAR(c.camera_radius, 0.6, 1e-12);
  const AxisConfig& cam = c.axis(AxisRole::camera_elevation);
  EXPECT_EQ(cam.unit, 2);
  EXPECT_NEAR(cam.soft_max, 85 * kDeg, 1e-12);
  EXPECT_NEAR(cam.counts_per_radian, 1000 / kDeg, 1e-6);
  EXPECT_NEAR(c.axis(AxisRole::light_azimuth).home_position, 90 * kDeg, 1e-12);
  EXPECT_EQ(c.camera.driver, "virtual");
}

TEST(RigConfig, LoadsTheExampleRig) {
  const RigConfig c = RigConfig::load(std::string(GONIO_SOURCE_DIR) + "/config/example-rig.toml");
  EXPECT_EQ(c.connection.device, "/dev/ttyUSB0");
  EXPECT_EQ(c.axis(AxisRole::camera_elevation).profile.name, "gonio_explicit");
  EXPECT_EQ(c.axis(AxisRole::camera_elevation).profile.quick_stopped, 1u << 7);
  const RegisterProfile& iai = c.axis(AxisRole::turntable).profile;
  EXPECT_EQ(iai.name, "iai_robo_cylinder");
  EXPECT_EQ(iai.target_position, 0x9900);
  EXPECT_EQ(iai.position_band, 0x9902);
  EXPECT_EQ(iai.acceleration_width, 16);
  EXPECT_EQ(iai.velocity_width, 32);
  EXPECT_DOUBLE_EQ(iai.acceleration_unit, 9800);
  EXPECT_EQ(iai.start, 0u);
  EXPECT_EQ(iai.moving, 0u);
  EXPECT_EQ(iai.enable, 1u << 12);
  EXPECT_NEAR(c.light_pivot_height, 0.04, 1e-12);
  EXPECT_NEAR(c.light_side_offset, 0.035, 1e-12);
  EXPECT_EQ(c.camera.driver, "aravis");
  EXPECT_NEAR(c.camera.exposure, 0.015, 1e-12);
  EXPECT_EQ(c.light.driver, "usb");
  EXPECT_EQ(c.light.vendor, 0x16c0);
  EXPECT_EQ(c.light.on_command, (std::vector<std::uint8_t>{0xff, 0x01}));
  EXPECT_EQ(c.light.endpoint, 2);
}

std::string config_error(const std::string& text) {
  try {
    RigConfig::parse(text, "rig.toml");
  } catch (const base::ConfigError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(RigConfig, RejectsBadFilesNamingLineAndKey) {
  const std::string geometry = minimal_geometry(), axes = minimal_axes();
  EXPECT_EQ(config_error(geometry + axes), "(no error)");
  EXPECT_TRUE(Contains(config_error("speed = 3\n" + geometry + axes), "rig.toml:1: speed: unknown key"));
  EXPECT_TRUE(Contains(config_error("[geometry]\ncamera_radius_mm = 600\nlight_radius_mm = 600\nwobble = 1\n" + axes),
                       "rig.toml:4: geometry.wobble: unknown key"));
  EXPECT_TRUE(Contains(config_error("[geometry]\ncamera_radius_mm = -5\nlight_radius_mm = 600\n" + axes),
                       "rig.toml:2: geometry.camera_radius_mm: -5 is out of range"));
  EXPECT_TRUE(Contains(config_error(geometry + axes.substr(0, axes.rfind("[[axis]]"))),
                       "needs exactly one light_elevation axis"));
  EXPECT_TRUE(Contains(config_error(geometry + "[[axis]]\nname = \"x\"\nrole = \"spinner\"\n"),
                       "rig.toml:6: axis[0].role: must be turntable, camera_elevation, light_azimuth or "
                       "light_elevation, not 'spinner'"));
  EXPECT_TRUE(Contains(config_error("name = \n"), "rig.toml:1:"));
  EXPECT_TRUE(Contains(config_error(axes), "geometry: missing"));
  EXPECT_THROW(RigConfig::load("/no/such/rig.toml"), base::ConfigError);
  // Profiles: required bits cannot be left out, one command per bit, maxima of at least one step.
  EXPECT_TRUE(Contains(config_error("[profiles.p]\nhome_bit = \"none\"\n" + geometry + axes),
                       "rig.toml:2: profiles.p.home_bit: must be an integer"));
  EXPECT_TRUE(Contains(config_error("[profiles.p]\nstart_bit = \"off\"\n" + geometry + axes),
                       "profiles.p.start_bit: must be a bit number 0-15 or \"none\""));
  EXPECT_TRUE(
      Contains(config_error("[profiles.p]\nstop_bit = 2\n" + geometry + axes), "two control commands share a bit"));
  EXPECT_TRUE(
      Contains(config_error("[profiles.p]\nvelocity_width = 24\n" + geometry + axes), "widths must be 16 or 32"));
  std::string slow = axes;
  slow.insert(slow.find("counts_per_degree"), "profile = \"p\"\n");
  EXPECT_TRUE(Contains(config_error("[profiles.p]\nacceleration_unit = 9800\n" + geometry + slow),
                       "axis[0].max_acceleration_deg_s2: is below one acceleration step of profile 'p' (98.0"));
}

// What parses but cannot be a rig: an empty or unprintable axis name, a response curve that is
// not there, no separation between the arms, an elevation arm past the zenith, a pivot beyond
// the arm's reach, a simulated material no Lafortune lobe can be. Each named by file:line:key.
TEST(RigConfig, RefusesWhatNoRigCanBeNamingLineAndKey) {
  const std::string geometry = minimal_geometry(), axes = minimal_axes();
  auto with_axis0 = [&](const std::string& from, const std::string& to) {
    std::string a = axes;
    a.replace(a.find(from), from.size(), to);
    return geometry + a;
  };
  EXPECT_TRUE(
      Contains(config_error(with_axis0("name = \"a0\"", "name = \"\"")), "rig.toml:5: axis[0].name: must be a name"));
  EXPECT_TRUE(Contains(config_error(with_axis0("name = \"a0\"", "name = \"a\\u0000b\"")),
                       "rig.toml:5: axis[0].name: 'a\\0b' holds a control character"));
  EXPECT_TRUE(Contains(config_error(geometry + "min_separation_deg = 0\n" + axes),
                       "rig.toml:4: geometry.min_separation_deg: must be above 0"));
  EXPECT_TRUE(Contains(config_error(geometry + "camera_pivot_height_mm = 99999\n" + axes),
                       "rig.toml:4: geometry.camera_pivot_height_mm: must be within the camera arm's reach"));
  EXPECT_TRUE(Contains(config_error(geometry + "light_pivot_height_mm = -700\n" + axes),
                       "rig.toml:4: geometry.light_pivot_height_mm: must be within the light arm's reach"));
  // axis[1] is the camera's elevation: 180 degrees would be over the zenith and down the far side.
  std::string elevation = axes;
  const std::size_t second = elevation.find("soft_max_deg = 80", elevation.find("camera_elevation"));
  elevation.replace(second, 17, "soft_max_deg = 180");
  EXPECT_TRUE(Contains(config_error(geometry + elevation),
                       "axis[1].soft_max_deg: an elevation arm's limit must lie within ±90°"));
  EXPECT_EQ(config_error(with_axis0("soft_max_deg = 80", "soft_max_deg = 180")), "(no error)")
      << "a turntable turns as far as it likes";
  const std::string camera = "[camera]\ndriver = \"virtual\"\nresponse = \"/no/such/response.json\"\n";
  EXPECT_TRUE(
      Contains(config_error(geometry + axes + camera), "camera.response: '/no/such/response.json' is not a file"));
  EXPECT_NO_THROW(RigConfig::parse(geometry + axes + camera, "rig.toml",
                                   RigConfig::Files::may_be_made));  // gonio rig response makes it
}

// Invalid UTF-8 is reported at the line and column of its first byte, wherever it stands (toml++
// alone puts one that begins a line on the line before).
TEST(RigConfig, ReportsInvalidUtf8AtItsLine) {
  const std::string geometry = minimal_geometry(), axes = minimal_axes();
  auto at = [](const std::string& text) {
    try {
      RigConfig::parse(text, "rig.toml");
      return std::string("(no error)");
    } catch (const base::ConfigError& e) {
      return std::string(e.what());
    }
  };
  EXPECT_EQ(at(geometry + "\xff = 1\n" + axes),
            "rig.toml:4: invalid UTF-8: byte 0xFF at column 1 does not begin a valid character");
  EXPECT_EQ(at(geometry + "# caf\xe9\n" + axes),
            "rig.toml:4: invalid UTF-8: byte 0xE9 at column 6 does not begin a valid character");
  EXPECT_EQ(at("name = \"\xed\xa0\x80\"\n" + geometry + axes),  // a surrogate, U+D800
            "rig.toml:1: invalid UTF-8: byte 0xED at column 9 does not begin a valid character");
  EXPECT_EQ(at("name = 1\r\n\xc0\xaf\n"),
            "rig.toml:2: invalid UTF-8: byte 0xC0 at column 1 does not begin a valid character");
  EXPECT_EQ(at(geometry + axes + "\n\n\xe2\x82"),
            "rig.toml:" + std::to_string(3 + 4 * 9 + 3) +
                ": invalid UTF-8: byte 0xE2 at column 1 begins a character the file ends inside");
  // Well-formed UTF-8 of every length is text like any other.
  EXPECT_EQ(at("name = \"caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x98\x80\"\n" + geometry + axes), "(no error)");
}

// Register layouts that cannot work are refused at load, naming the key: overlapping
// quantities (each as wide as its width in words) and a 32-bit value past register 65535.
TEST(RigConfig, RefusesOverlappingRegistersAndTheEndOfTheAddressSpace) {
  const std::string geometry = minimal_geometry(), axes = minimal_axes();
  EXPECT_EQ(config_error("[profiles.p]\ntarget_position = 2\n" + geometry + axes),
            "rig.toml:2: profiles.p.target_position: registers 2-3 overlap actual_position (registers 2-3)");
  EXPECT_EQ(config_error("[profiles.p]\ncontrol = 9\n" + geometry + axes),
            "rig.toml:2: profiles.p.control: register 9 overlaps status (register 9)");
  // Widths count: a 32-bit target at 0 takes register 1 too; a 16-bit one does not.
  EXPECT_EQ(config_error("[profiles.p]\nactual_position = 1\n" + geometry + axes),
            "rig.toml:2: profiles.p.actual_position: registers 1-2 overlap target_position (registers 0-1)");
  EXPECT_EQ(config_error("[profiles.p]\nwidth = 16\nactual_position = 1\n" + geometry + axes), "(no error)");
  EXPECT_EQ(config_error("[profiles.p]\nacceleration = 5\n" + geometry + axes),
            "rig.toml:2: profiles.p.acceleration: registers 5-6 overlap velocity (registers 4-5)");
  EXPECT_EQ(config_error("[profiles.p]\nposition_band = 10\n" + geometry + axes),
            "rig.toml:2: profiles.p.position_band: registers 10-11 overlap fault_code (register 10)");
  EXPECT_EQ(config_error("[profiles.p]\ntarget_position = 65535\n" + geometry + axes),
            "rig.toml:2: profiles.p.target_position: register 65535 holds a 32-bit value in registers 65535-65536, "
            "past the last register (65535)");
  EXPECT_EQ(config_error("[profiles.p]\nwidth = 16\ntarget_position = 65535\n" + geometry + axes), "(no error)");
}

// Counts per degree times the soft limits must fit the position register, signed as
// RegisterProfile::encode writes it; likewise the velocity and acceleration steps.
TEST(RigConfig, RefusesLimitsBeyondThePositionRegistersWidth) {
  const std::string geometry = minimal_geometry();
  auto axes = [](const std::string& cpd, const std::string& soft_max) {
    std::string a = minimal_axes();
    const std::string first = "counts_per_degree = 100\nsoft_min_deg = -10\nsoft_max_deg = 80\n";
    a.replace(
        a.find(first), first.size(),
        "profile = \"p\"\ncounts_per_degree = " + cpd + "\nsoft_min_deg = -10\nsoft_max_deg = " + soft_max + "\n");
    return a;
  };
  // 16 bits: 40 deg at 1000 counts/deg is 40000 counts, beyond 32767 though it would fit unsigned.
  EXPECT_EQ(config_error("[profiles.p]\nwidth = 16\n" + geometry + axes("1000", "40")),
            "rig.toml:13: axis[0].soft_max_deg: is 40000 counts at 1000 counts/deg, beyond the 16-bit register of "
            "profile 'p' (-32768 to 32767)");
  EXPECT_EQ(config_error("[profiles.p]\nwidth = 16\n" + geometry + axes("1000", "30")), "(no error)");
  EXPECT_EQ(config_error("[profiles.p]\nwidth = 16\n" + geometry + axes("4000", "5")),
            "rig.toml:12: axis[0].soft_min_deg: is -40000 counts at 4000 counts/deg, beyond the 16-bit register of "
            "profile 'p' (-32768 to 32767)");
  // 32 bits: 80 deg at 3e7 counts/deg is 2.4e9 counts.
  EXPECT_TRUE(Contains(config_error("[profiles.p]\n" + geometry + axes("3e7", "80")),
                       "rig.toml:12: axis[0].soft_max_deg: is 2400000000 counts at 30000000 counts/deg, beyond the "
                       "32-bit register of profile 'p' (-2147483648 to 2147483647)"));
  // The velocity register: 10 deg/s at 4000 counts/deg in a 16-bit register is 40000 steps.
  EXPECT_EQ(config_error("[profiles.p]\nwidth = 32\nvelocity_width = 16\n" + geometry + axes("4000", "5")),
            "rig.toml:15: axis[0].max_velocity_deg_s: is 40000 velocity steps at 4000 counts/deg, beyond the 16-bit "
            "register of profile 'p' (-32768 to 32767)");
}

// The simulator keeps unit 100 for its control registers (the drivers know nothing of it).
TEST(RegisterProfile, EncodesBothWidthsAndWordOrders) {
  RegisterProfile p = RegisterProfile::gonio();
  std::uint16_t r[2];
  for (bool high_first : {true, false}) {
    p.high_word_first = high_first;
    for (std::int64_t v : {0ll, 1ll, -1ll, 123456789ll, -2147483648ll, 2147483647ll}) {
      p.encode(v, r);
      EXPECT_EQ(p.decode(r), v);
    }
    p.encode(0x12345678, r);
    EXPECT_EQ(r[0], high_first ? 0x1234 : 0x5678);
  }
  EXPECT_THROW(p.encode(std::int64_t(1) << 40, r), std::out_of_range);
  p.width = 16;
  p.encode(-300, r);
  EXPECT_EQ(p.decode(r), -300);
  EXPECT_THROW(p.encode(40000, r), std::out_of_range);
}

}  // namespace
}  // namespace gonio::drivers
