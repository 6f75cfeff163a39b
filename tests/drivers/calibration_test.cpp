// Intrinsics from chessboard photographs: OpenCV's own sample set (Debian's opencv-doc, the left
// camera of its stereo pair), against the result OpenCV ships beside it (left_intrinsics.yml:
// fx = fy = 535.9, cx = 342.3, cy = 235.6, RMS 0.393 px with the aspect ratio fixed).

#include "gonio/drivers/calibration.h"

#include <filesystem>

#include <gtest/gtest.h>

namespace gonio::drivers {
namespace {

const std::filesystem::path kData = "/usr/share/doc/opencv-doc/examples/data";

std::vector<std::string> left_images() {
  std::vector<std::string> out;
  for (int k : {1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14}) {
    char name[32];
    std::snprintf(name, sizeof name, "left%02d.jpg", k);
    out.push_back((kData / name).string());
  }
  return out;
}

TEST(Calibration, OpenCvsChessboardsGiveOpenCvsIntrinsics) {
  if (!std::filesystem::exists(kData / "left01.jpg")) GTEST_SKIP() << "opencv-doc is not installed (.ci/install-deps installs it)";
  ChessboardOptions o;
  o.columns = 9;
  o.rows = 6;
  o.square = 0.025;
  o.fix_aspect_ratio = true;
  const IntrinsicsResult r = calibrate_intrinsics(left_images(), o);
  EXPECT_EQ(r.used, 13);
  EXPECT_TRUE(r.rejected.empty());
  EXPECT_EQ(r.camera.width, 640);
  EXPECT_EQ(r.camera.height, 480);
  EXPECT_NEAR(r.camera.fx, 535.9, 2.0);
  EXPECT_DOUBLE_EQ(r.camera.fx, r.camera.fy);
  EXPECT_NEAR(r.camera.cx, 342.3 + 0.5, 2.0);  // gonio's pixel centres at +0.5
  EXPECT_NEAR(r.camera.cy, 235.6 + 0.5, 2.0);
  EXPECT_NEAR(r.camera.distortion[0], -0.266, 0.03);
  EXPECT_NEAR(r.rms, 0.393, 0.05);
  ASSERT_EQ(r.per_view_rms.size(), 13u);
  std::printf("13 images: fx %.2f, cx %.2f, cy %.2f, k1 %.4f, RMS %.4f px (OpenCV's sample: 535.92, 342.28, 235.57, -0.2664, 0.3926)\n",
              r.camera.fx, r.camera.cx - 0.5, r.camera.cy - 0.5, r.camera.distortion[0], r.rms);
}

TEST(Calibration, SaysWhatIsWrong) {
  if (!std::filesystem::exists(kData / "left01.jpg")) GTEST_SKIP() << "opencv-doc is not installed";
  ChessboardOptions wrong;
  wrong.columns = 7;
  wrong.rows = 5;
  try {
    calibrate_intrinsics(left_images(), wrong);
    FAIL();
  } catch (const CameraError& e) {
    EXPECT_NE(std::string(e.what()).find("three images with the chessboard found, 0 had it"), std::string::npos) << e.what();
  }
  const std::vector<std::string> missing = {"/nonexistent/board.png"};
  EXPECT_THROW(calibrate_intrinsics(missing, ChessboardOptions{}), CameraError);
  ChessboardOptions square;
  square.columns = square.rows = 6;
  EXPECT_THROW(calibrate_intrinsics(left_images(), square), CameraError);
  // Another size among them.
  std::vector<std::string> mixed = left_images();
  mixed.push_back((kData / "chessboard.png").string());
  try {
    calibrate_intrinsics(mixed, ChessboardOptions{});
    FAIL();
  } catch (const CameraError& e) {
    EXPECT_NE(std::string(e.what()).find("chessboard.png is "), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace gonio::drivers
