// The camera's calibration file: what `gonio rig calibrate` and `gonio rig radiometry` write is
// read back as it was, a colour camera's channel balance included; a broken one is refused
// naming its key. (The balance applied to a colour scan's frames: GonioCli.BenchInColourFitsEachChannel.)
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "gonio/rig/rig.h"

namespace gonio::rig {
namespace {

drivers::CameraCalibration example() {
  drivers::CameraCalibration c;
  c.width = 640;
  c.height = 480;
  c.fx = c.fy = 800;
  c.cx = 320;
  c.cy = 240;
  c.counts_per_radiance = 1.5e4;
  c.channel_balance = {0.45, 1.0, 0.7};
  return c;
}

TEST(CalibrationFile, IsReadBackAsItWasWritten) {
  const drivers::CameraCalibration back = calibration_from_json(calibration_to_json(example()));
  EXPECT_EQ(back.width, 640);
  EXPECT_DOUBLE_EQ(back.counts_per_radiance, 1.5e4);
  EXPECT_EQ(back.channel_balance, (std::array<double, 3>{0.45, 1.0, 0.7}));
  EXPECT_DOUBLE_EQ(back.counts_per_radiance_of(0, 3), 0.45 * 1.5e4);
  EXPECT_DOUBLE_EQ(back.counts_per_radiance_of(0, 1), 1.5e4);  // a mono frame sees no filter
  // A file from before the balance was measured: every channel alike.
  nlohmann::json old = calibration_to_json(example());
  old.erase("channel_balance");
  EXPECT_EQ(calibration_from_json(old).channel_balance, (std::array<double, 3>{1.0, 1.0, 1.0}));
}

TEST(CalibrationFile, ABrokenChannelBalanceIsRefusedByName) {
  for (const nlohmann::json& bad :
       {nlohmann::json{0.5, 1.0}, nlohmann::json{0.5, 0.0, 1.0}, nlohmann::json{0.5, "x", 1.0}, nlohmann::json(2.0)}) {
    nlohmann::json j = calibration_to_json(example());
    j["channel_balance"] = bad;
    try {
      calibration_from_json(j);
      FAIL() << "took channel_balance " << bad;
    } catch (const std::invalid_argument& e) {
      EXPECT_EQ(std::string(e.what()).rfind("channel_balance: takes three", 0), 0u) << e.what();
    }
  }
}

}  // namespace
}  // namespace gonio::rig
