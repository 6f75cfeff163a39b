// Intrinsics from chessboard photographs: OpenCV's own sample set (Debian's opencv-doc, the left
// camera of its stereo pair), against the result OpenCV ships beside it (left_intrinsics.yml:
// fx = fy = 535.9, cx = 342.3, cy = 235.6, RMS 0.393 px with the aspect ratio fixed); and
// photographs of a chessboard and a ChArUco board made by a known camera, against its truth.

#include "gonio/imaging/calibration.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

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
  if (!std::filesystem::exists(kData / "left01.jpg"))
    GTEST_SKIP() << "opencv-doc is not installed (.ci/install-deps installs it)";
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
  // OpenCV's sample refines every corner in a window of 23 x 23 pixels, which in its slanted
  // views reaches the neighbouring corners; gonio keeps the window within the corner's squares
  // and fits them better: 0.245 px against the sample's 0.393.
  EXPECT_LT(r.rms, 0.3);
  EXPECT_GT(r.rms, 0.15);
  ASSERT_EQ(r.per_view_rms.size(), 13u);
  std::printf(
      "13 images: fx %.2f, cx %.2f, cy %.2f, k1 %.4f, RMS %.4f px (OpenCV's sample: 535.92, 342.28, 235.57, -0.2664, "
      "0.3926)\n",
      r.camera.fx, r.camera.cx - 0.5, r.camera.cy - 0.5, r.camera.distortion[0], r.rms);
}

// The camera the synthetic photographs are taken with (OpenCV's convention: centres at 0).
constexpr int kWidth = 800, kHeight = 600;
constexpr double kFx = 700, kFy = 700, kCx = 410, kCy = 290;

// The board's picture (`pixel` metres per pixel, origin at the board's first corner minus
// `margin` pixels) seen from eight poses: each pixel of the photograph looks up the board through
// the homography K [r1 r2 t] of its pose; a little noise, as a sensor adds.
std::vector<Frame> photograph(const cv::Mat& picture, double pixel, double margin, double board_w, double board_h) {
  const cv::Matx33d K(kFx, 0, kCx, 0, kFy, kCy, 0, 0, 1);
  // Board metres from picture pixels.
  const cv::Matx33d S(pixel, 0, -margin * pixel, 0, pixel, -margin * pixel, 0, 0, 1);
  std::vector<Frame> frames;
  cv::RNG rng(7);
  for (int k = 0; k < 8; ++k) {
    const double ax = 0.45 * std::sin(0.9 * k + 0.3), ay = 0.45 * std::cos(1.3 * k), az = 0.2 * k;
    cv::Matx33d R;
    cv::Rodrigues(cv::Vec3d(ax, ay, az), R);
    // The board's centre about 0.25 m ahead, moved around the field so that every part of the
    // image sees corners (the distortion is measured only where they are).
    const cv::Vec3d centre(0.06 * std::sin(0.8 * k + 0.5), 0.045 * std::cos(1.7 * k), 0.24 + 0.01 * k);
    const cv::Vec3d t = centre - R * cv::Vec3d(board_w / 2, board_h / 2, 0);
    const cv::Matx33d P(R(0, 0), R(0, 1), t[0], R(1, 0), R(1, 1), t[1], R(2, 0), R(2, 1), t[2]);
    const cv::Matx33d H = K * P * S;  // picture pixels -> photograph pixels
    cv::Mat photo;
    cv::warpPerspective(picture, photo, cv::Mat(H), cv::Size(kWidth, kHeight), cv::INTER_AREA, cv::BORDER_CONSTANT,
                        cv::Scalar(128));
    cv::Mat noise(photo.size(), CV_16SC1);
    rng.fill(noise, cv::RNG::NORMAL, 0, 2);
    cv::Mat noisy;
    photo.convertTo(noisy, CV_16SC1);
    noisy += noise;
    Frame f;
    f.width = kWidth;
    f.height = kHeight;
    f.format = PixelFormat::mono8;
    f.max_value = 255;
    f.exposure = 0.01;
    for (int y = 0; y < kHeight; ++y)
      for (int x = 0; x < kWidth; ++x)
        f.pixels.push_back(static_cast<std::uint16_t>(std::clamp<int>(noisy.at<short>(y, x), 0, 255)));
    frames.push_back(std::move(f));
  }
  return frames;
}

void expect_truth(const IntrinsicsResult& r) {
  EXPECT_EQ(r.used, 8) << (r.rejected.empty() ? "" : r.rejected.front());
  EXPECT_NEAR(r.camera.fx / kFx, 1.0, 0.005);
  EXPECT_NEAR(r.camera.fy / kFy, 1.0, 0.005);
  EXPECT_NEAR(r.camera.cx, kCx + 0.5, 3.0);  // gonio's pixel centres at +0.5
  EXPECT_NEAR(r.camera.cy, kCy + 0.5, 3.0);
  // No lens distortion: the fitted model moves no pixel of the image by more than a pixel (its
  // coefficients trade off against each other; their effect is what counts).
  const auto& d = r.camera.distortion;  // k1, k2, p1, p2, k3
  double worst = 0;
  for (int v = kHeight / 10; v <= kHeight * 9 / 10; v += kHeight / 10)  // the central 80 %, where boards were
    for (int u = kWidth / 10; u <= kWidth * 9 / 10; u += kWidth / 10) {
      const double x = (u - kCx) / kFx, y = (v - kCy) / kFy, r2 = x * x + y * y;
      const double radial = d[0] * r2 + d[1] * r2 * r2 + d[4] * r2 * r2 * r2;
      const double dx = x * radial + 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x),
                   dy = y * radial + d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y;
      worst = std::max(worst, std::hypot(kFx * dx, kFy * dy));
    }
  EXPECT_LT(worst, 1.0) << "pixels the distortion model moves";
  EXPECT_LT(r.rms, 0.3);
}

// An 8 x 6 ChArUco board of 20 mm squares and 15 mm markers (4x4_50), and its picture at
// kCharucoPixel metres per pixel inside a kCharucoMargin-pixel white margin.
constexpr double kCharucoPixel = 0.00025;
constexpr int kCharucoMargin = 40;

ChessboardOptions charuco_options() {
  ChessboardOptions o;
  o.charuco = true;
  o.columns = 8;
  o.rows = 6;
  o.square = 0.02;
  o.marker = 0.015;
  o.dictionary = "4x4_50";
  return o;
}

cv::Mat charuco_picture(const ChessboardOptions& o) {
  const auto board =
      cv::aruco::CharucoBoard::create(o.columns, o.rows, static_cast<float>(o.square), static_cast<float>(o.marker),
                                      cv::aruco::getPredefinedDictionary(cv::aruco::DICT_4X4_50));
  const int per_square = static_cast<int>(o.square / kCharucoPixel);
  cv::Mat picture;
  board->draw(cv::Size(o.columns * per_square + 2 * kCharucoMargin, o.rows * per_square + 2 * kCharucoMargin), picture,
              kCharucoMargin);
  return picture;
}

TEST(Calibration, AChessboardPhotographedByAKnownCameraGivesItsIntrinsics) {
  // 10 x 7 squares of 14 mm (9 x 6 inner corners), drawn at 0.175 mm per pixel, a white margin:
  // small enough to stay whole in every photograph, as a chessboard must.
  const double pixel = 0.000175, square = 0.014;
  const int per_square = static_cast<int>(square / pixel), margin = 40;
  cv::Mat picture(7 * per_square + 2 * margin, 10 * per_square + 2 * margin, CV_8UC1, cv::Scalar(255));
  for (int j = 0; j < 7; ++j)
    for (int i = 0; i < 10; ++i)
      if ((i + j) % 2 == 0)
        picture(cv::Rect(margin + i * per_square, margin + j * per_square, per_square, per_square)).setTo(0);
  // Inner corners start one square in: the board's frame at the first inner corner.
  const auto frames = photograph(picture, pixel, margin + per_square, 8 * square, 5 * square);
  const std::vector<std::string> names(frames.size(), "synthetic");
  ChessboardOptions o;
  o.square = square;
  const IntrinsicsResult r = calibrate_intrinsics(frames, names, o);
  expect_truth(r);
  std::printf("chessboard, 8 photographs: fx %.2f fy %.2f cx %.2f cy %.2f (truth %.0f %.0f %.0f %.0f), RMS %.3f px\n",
              r.camera.fx, r.camera.fy, r.camera.cx - 0.5, r.camera.cy - 0.5, kFx, kFy, kCx, kCy, r.rms);
}

TEST(Calibration, AChArUcoBoardPhotographedByAKnownCameraGivesItsIntrinsics) {
  ChessboardOptions o = charuco_options();
  ASSERT_EQ(o.validate(), "");
  // OpenCV's board frame: the outer corner of the first square; the picture's y runs the same way.
  auto frames = photograph(charuco_picture(o), kCharucoPixel, kCharucoMargin, o.columns * o.square, o.rows * o.square);
  // Part of the board out of view in one photograph: ChArUco still finds the corners it shows.
  Frame& cut = frames[3];
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth / 3; ++x) cut.pixels[static_cast<std::size_t>(y) * kWidth + x] = 128;
  const std::vector<std::string> names(frames.size(), "synthetic");
  const IntrinsicsResult r = calibrate_intrinsics(frames, names, o);
  expect_truth(r);
  std::printf(
      "ChArUco, 8 photographs (one a third hidden): fx %.2f fy %.2f cx %.2f cy %.2f (truth %.0f %.0f %.0f %.0f), RMS "
      "%.3f px\n",
      r.camera.fx, r.camera.fy, r.camera.cx - 0.5, r.camera.cy - 0.5, kFx, kFy, kCx, kCy, r.rms);
  // A wrong dictionary finds no marker, and says so.
  o.dictionary = "6x6_250";
  try {
    calibrate_intrinsics(frames, names, o);
    FAIL();
  } catch (const CameraError& e) {
    EXPECT_NE(std::string(e.what()).find("three images with the ChArUco board found, 0 had it"), std::string::npos)
        << e.what();
  }
  o.dictionary = "4x4_9";
  EXPECT_EQ(o.validate(), "no ArUco dictionary '4x4_9' (4x4_50 ... 7x7_1000)");
  o.dictionary = "4x4_50";
  o.marker = 0.02;
  EXPECT_EQ(o.validate(), "a ChArUco board's markers must be smaller than its squares");
}

// A photograph that shows only two rows of squares has its corners on one line of the board:
// refused by name, while the others calibrate.
TEST(Calibration, AChArUcoViewWithItsCornersOnOneLineIsRefused) {
  const ChessboardOptions o = charuco_options();
  const cv::Mat picture = charuco_picture(o);
  const int per_square = static_cast<int>(o.square / kCharucoPixel), margin = kCharucoMargin;
  auto frames = photograph(picture, kCharucoPixel, margin, o.columns * o.square, o.rows * o.square);
  // Square rows 2 and 3 alone: their markers give the corners between them, one row of them.
  cv::Mat strip(picture.size(), picture.type(), cv::Scalar(255));
  const cv::Rect rows23(0, margin + 2 * per_square, picture.cols, 2 * per_square);
  picture(rows23).copyTo(strip(rows23));
  frames.push_back(photograph(strip, kCharucoPixel, margin, o.columns * o.square, o.rows * o.square)[2]);
  std::vector<std::string> names;
  for (std::size_t k = 0; k < frames.size(); ++k) names.push_back("view " + std::to_string(k));
  const IntrinsicsResult r = calibrate_intrinsics(frames, names, o);
  EXPECT_EQ(r.used, 8);
  ASSERT_EQ(r.rejected.size(), 1u);
  EXPECT_EQ(r.rejected[0].rfind("view 8: its ", 0), 0u) << r.rejected[0];
  EXPECT_NE(r.rejected[0].find("ChArUco corners lie on one line of the board"), std::string::npos) << r.rejected[0];
  EXPECT_NEAR(r.camera.fx / kFx, 1.0, 0.005);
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
    EXPECT_NE(std::string(e.what()).find("three images with the chessboard found, 0 had it"), std::string::npos)
        << e.what();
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
