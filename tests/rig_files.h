#pragma once
// Rig files for tests: the simulated rig's, and the least a rig file needs, for tests to add to
// or break. GONIO_SOURCE_DIR is the test target's.

#include <string>

#include "gonio/device/rig_config.h"

namespace gonio::test {

// config/sim.toml: the rig gonio-sim simulates.
inline drivers::RigConfig sim_rig() {
  return drivers::RigConfig::load(std::string(GONIO_SOURCE_DIR) + "/config/sim.toml");
}

// The least a rig file needs: geometry and one axis of each role.
inline std::string minimal_geometry() {
  return "[geometry]\ncamera_radius_mm = 600\nlight_radius_mm = 600\n";
}
inline std::string minimal_axes() {
  std::string axes;
  const char* roles[] = {"turntable", "camera_elevation", "light_azimuth", "light_elevation"};
  for (int i = 0; i < 4; ++i)
    axes += "[[axis]]\nname = \"a" + std::to_string(i) + "\"\nrole = \"" + roles[i] +
            "\"\nunit = " + std::to_string(i + 1) +
            "\ncounts_per_degree = 100\nsoft_min_deg = -10\nsoft_max_deg = 80\nmax_velocity_deg_s = 10\n"
            "max_acceleration_deg_s2 = 20\n";
  return axes;
}

}  // namespace gonio::test
