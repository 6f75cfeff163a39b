#include "gonio/drivers/calibration.h"

#include <cmath>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "gonio/drivers/colour.h"

namespace gonio::drivers {

std::string ChessboardOptions::validate() const {
  if (columns < 2 || rows < 2 || columns > 100 || rows > 100) return "a chessboard has 2 to 100 inner corners each way";
  if (columns == rows) return "a square chessboard's orientation is ambiguous: give one with columns != rows";
  if (!(square > 0) || !std::isfinite(square)) return "the square size must be a positive length";
  return {};
}

namespace {

// 8-bit grey for the corner finder: grey as it is, colour and mosaics by their mean, scaled to the
// frame's top.
cv::Mat grey8(const Frame& f) {
  const int ch = channels(f.format);
  const double top = f.max_value > 0 ? f.max_value : (bits_per_value(f.format) == 8 ? 255.0 : 65535.0);
  cv::Mat out(f.height, f.width, CV_8UC1);
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x) {
      double v = 0;
      for (int c = 0; c < ch; ++c) v += f.pixels[(static_cast<std::size_t>(y) * f.width + x) * ch + c];
      out.at<std::uint8_t>(y, x) = cv::saturate_cast<std::uint8_t>(255.0 * v / ch / top);
    }
  return out;
}

IntrinsicsResult calibrate(const std::vector<cv::Mat>& images, std::span<const std::string> names, const ChessboardOptions& o) {
  if (auto why = o.validate(); !why.empty()) throw CameraError("chessboard: " + why);
  IntrinsicsResult r;
  const cv::Size board(o.columns, o.rows);
  std::vector<cv::Point3f> object;
  for (int j = 0; j < o.rows; ++j)
    for (int i = 0; i < o.columns; ++i) object.emplace_back(static_cast<float>(i * o.square), static_cast<float>(j * o.square), 0.0f);
  std::vector<std::vector<cv::Point2f>> image_points;
  std::vector<std::vector<cv::Point3f>> object_points;
  cv::Size size;
  for (std::size_t k = 0; k < images.size(); ++k) {
    const cv::Mat& g = images[k];
    if (size.area() == 0) size = g.size();
    if (g.size() != size) throw CameraError(names[k] + " is " + std::to_string(g.cols) + "x" + std::to_string(g.rows) + ", the others " +
                                            std::to_string(size.width) + "x" + std::to_string(size.height));
    std::vector<cv::Point2f> corners;
    if (!cv::findChessboardCorners(g, board, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
      r.rejected.push_back(names[k] + ": no " + std::to_string(o.columns) + "x" + std::to_string(o.rows) + " chessboard found");
      continue;
    }
    cv::cornerSubPix(g, corners, cv::Size(11, 11), cv::Size(-1, -1), cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
    image_points.push_back(corners);
    object_points.push_back(object);
  }
  r.used = static_cast<int>(image_points.size());
  if (r.used < 3) throw CameraError("a calibration needs three images with the chessboard found, " + std::to_string(r.used) + " had it");
  cv::Mat K = cv::Mat::eye(3, 3, CV_64F), dist;
  std::vector<cv::Mat> rvecs, tvecs;
  const int flags = o.fix_aspect_ratio ? cv::CALIB_FIX_ASPECT_RATIO : 0;
  r.rms = cv::calibrateCamera(object_points, image_points, size, K, dist, rvecs, tvecs, flags);
  for (std::size_t k = 0; k < image_points.size(); ++k) {
    std::vector<cv::Point2f> projected;
    cv::projectPoints(object_points[k], rvecs[k], tvecs[k], K, dist, projected);
    r.per_view_rms.push_back(cv::norm(image_points[k], projected, cv::NORM_L2) / std::sqrt(double(projected.size())));
  }
  CameraCalibration& c = r.camera;
  c.width = size.width;
  c.height = size.height;
  c.fx = K.at<double>(0, 0);
  c.fy = K.at<double>(1, 1);
  c.cx = K.at<double>(0, 2) + 0.5;  // OpenCV's pixel centres sit at integers, gonio's at +0.5
  c.cy = K.at<double>(1, 2) + 0.5;
  for (int k = 0; k < 5 && k < static_cast<int>(dist.total()); ++k) c.distortion[k] = dist.at<double>(k);
  return r;
}

}  // namespace

IntrinsicsResult calibrate_intrinsics(std::span<const Frame> frames, std::span<const std::string> names, const ChessboardOptions& o) {
  if (names.size() != frames.size()) throw CameraError("one name per frame");
  std::vector<cv::Mat> images;
  for (const Frame& f : frames) images.push_back(grey8(f));
  return calibrate(images, names, o);
}

IntrinsicsResult calibrate_intrinsics(std::span<const std::string> files, const ChessboardOptions& o) {
  std::vector<cv::Mat> images;
  for (const auto& f : files) {
    cv::Mat g = cv::imread(f, cv::IMREAD_GRAYSCALE);
    if (g.empty()) throw CameraError("cannot read the image " + f);
    images.push_back(g);
  }
  return calibrate(images, files, o);
}

}  // namespace gonio::drivers
