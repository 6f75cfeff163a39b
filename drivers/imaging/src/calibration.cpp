#include "gonio/imaging/calibration.h"

#include <algorithm>
#include <cmath>
#include <set>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "gonio/imaging/colour.h"

namespace gonio::drivers {

namespace {

// OpenCV's predefined ArUco dictionaries by their names without DICT_: 4x4_50 ... 7x7_1000.
int dictionary_id(const std::string& name) {
  static const std::pair<const char*, int> names[] = {
      {"4x4_50", cv::aruco::DICT_4X4_50},   {"4x4_100", cv::aruco::DICT_4X4_100},
      {"4x4_250", cv::aruco::DICT_4X4_250}, {"4x4_1000", cv::aruco::DICT_4X4_1000},
      {"5x5_50", cv::aruco::DICT_5X5_50},   {"5x5_100", cv::aruco::DICT_5X5_100},
      {"5x5_250", cv::aruco::DICT_5X5_250}, {"5x5_1000", cv::aruco::DICT_5X5_1000},
      {"6x6_50", cv::aruco::DICT_6X6_50},   {"6x6_100", cv::aruco::DICT_6X6_100},
      {"6x6_250", cv::aruco::DICT_6X6_250}, {"6x6_1000", cv::aruco::DICT_6X6_1000},
      {"7x7_50", cv::aruco::DICT_7X7_50},   {"7x7_100", cv::aruco::DICT_7X7_100},
      {"7x7_250", cv::aruco::DICT_7X7_250}, {"7x7_1000", cv::aruco::DICT_7X7_1000}};
  for (const auto& [n, id] : names)
    if (name == n) return id;
  return -1;
}

}  // namespace

std::string ChessboardOptions::validate() const {
  if (columns < 2 || rows < 2 || columns > 100 || rows > 100)
    return charuco ? "a ChArUco board has 2 to 100 squares each way"
                   : "a chessboard has 2 to 100 inner corners each way";
  if (!charuco && columns == rows)
    return "a square chessboard's orientation is ambiguous: give one with columns != rows";
  if (!(square > 0) || !std::isfinite(square)) return "the square size must be a positive length";
  if (charuco) {
    if (!(marker > 0 && marker < square)) return "a ChArUco board's markers must be smaller than its squares";
    const int id = dictionary_id(dictionary);
    if (id < 0) return "no ArUco dictionary '" + dictionary + "' (4x4_50 ... 7x7_1000)";
    if (cv::aruco::getPredefinedDictionary(id)->bytesList.rows < columns * rows / 2)
      return "the dictionary " + dictionary + " holds fewer markers than a " + std::to_string(columns) + "x" +
             std::to_string(rows) + " board needs";
  }
  return {};
}

namespace {

cv::Ptr<cv::aruco::CharucoBoard> charuco_board(const ChessboardOptions& o) {
  return cv::aruco::CharucoBoard::create(o.columns, o.rows, static_cast<float>(o.square), static_cast<float>(o.marker),
                                         cv::aruco::getPredefinedDictionary(dictionary_id(o.dictionary)));
}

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

// The first image sets the size; another size is an error that names the image.
void same_size(const cv::Mat& g, cv::Size& size, const std::string& name) {
  if (size.area() == 0) size = g.size();
  if (g.size() != size)
    throw CameraError(name + " is " + std::to_string(g.cols) + "x" + std::to_string(g.rows) + ", the others " +
                      std::to_string(size.width) + "x" + std::to_string(size.height));
}

// The intrinsics from each view's board points and where they were found (a ChArUco board's
// found corners are a chessboard's, so one solver serves both), with per-view errors, in
// gonio's convention.
IntrinsicsResult solve(IntrinsicsResult r, const std::vector<std::vector<cv::Point3f>>& object_points,
                       const std::vector<std::vector<cv::Point2f>>& image_points, cv::Size size,
                       const ChessboardOptions& o, const std::string& board) {
  r.used = static_cast<int>(image_points.size());
  if (r.used < 3)
    throw CameraError("a calibration needs three images with the " + board + " found, " + std::to_string(r.used) +
                      " had it");
  cv::Mat K = cv::Mat::eye(3, 3, CV_64F), dist;
  std::vector<cv::Mat> rvecs, tvecs;
  try {
    r.rms = cv::calibrateCamera(object_points, image_points, size, K, dist, rvecs, tvecs,
                                o.fix_aspect_ratio ? cv::CALIB_FIX_ASPECT_RATIO : 0);
  } catch (const cv::Exception& e) {
    throw CameraError("the " + board + " calibration failed: " + e.msg);
  }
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

// A ChArUco calibration: markers found, the chessboard corners between them interpolated.
IntrinsicsResult calibrate_charuco(const std::vector<cv::Mat>& images, std::span<const std::string> names,
                                   const ChessboardOptions& o) {
  IntrinsicsResult r;
  const cv::Ptr<cv::aruco::CharucoBoard> board = charuco_board(o);
  std::vector<std::vector<cv::Point3f>> object_points;
  std::vector<std::vector<cv::Point2f>> image_points;
  cv::Size size;
  for (std::size_t k = 0; k < images.size(); ++k) {
    const cv::Mat& g = images[k];
    same_size(g, size, names[k]);
    std::vector<std::vector<cv::Point2f>> markers;
    std::vector<int> marker_ids;
    cv::aruco::detectMarkers(g, board->dictionary, markers, marker_ids);
    cv::Mat c, i;
    const int found =
        marker_ids.empty() ? 0 : cv::aruco::interpolateCornersCharuco(markers, marker_ids, g, board, c, i);
    if (found < 6) {
      r.rejected.push_back(names[k] + ": " + std::to_string(marker_ids.size()) + " ArUco markers (" + o.dictionary +
                           ") and " + std::to_string(found) + " ChArUco corners found, fewer than 6");
      continue;
    }
    // Corners all on one line of the board give no homography: the view says nothing of the lens.
    std::set<int> rows, columns;
    for (int j = 0; j < found; ++j) {
      rows.insert(i.at<int>(j) / (o.columns - 1));
      columns.insert(i.at<int>(j) % (o.columns - 1));
    }
    if (rows.size() < 2 || columns.size() < 2) {
      r.rejected.push_back(names[k] + ": its " + std::to_string(found) +
                           " ChArUco corners lie on one line of the board");
      continue;
    }
    std::vector<cv::Point3f> obj;
    std::vector<cv::Point2f> img;
    for (int j = 0; j < found; ++j) {
      obj.push_back(board->chessboardCorners[static_cast<std::size_t>(i.at<int>(j))]);
      img.push_back(c.at<cv::Point2f>(j));
    }
    object_points.push_back(obj);
    image_points.push_back(img);
  }
  return solve(std::move(r), object_points, image_points, size, o, "ChArUco board");
}

IntrinsicsResult calibrate(const std::vector<cv::Mat>& images, std::span<const std::string> names,
                           const ChessboardOptions& o) {
  if (auto why = o.validate(); !why.empty())
    throw CameraError(std::string(o.charuco ? "ChArUco board: " : "chessboard: ") + why);
  if (o.charuco) return calibrate_charuco(images, names, o);
  IntrinsicsResult r;
  const cv::Size board(o.columns, o.rows);
  std::vector<cv::Point3f> object;
  for (int j = 0; j < o.rows; ++j)
    for (int i = 0; i < o.columns; ++i)
      object.emplace_back(static_cast<float>(i * o.square), static_cast<float>(j * o.square), 0.0f);
  std::vector<std::vector<cv::Point2f>> image_points;
  std::vector<std::vector<cv::Point3f>> object_points;
  cv::Size size;
  for (std::size_t k = 0; k < images.size(); ++k) {
    const cv::Mat& g = images[k];
    same_size(g, size, names[k]);
    std::vector<cv::Point2f> corners;
    if (!cv::findChessboardCorners(g, board, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
      r.rejected.push_back(names[k] + ": no " + std::to_string(o.columns) + "x" + std::to_string(o.rows) +
                           " chessboard found");
      continue;
    }
    // The refinement's window stays within its own square: a board that is small or seen
    // slanted in the frame would pull each corner towards its neighbours.
    double nearest = 1e300;
    for (int j = 0; j < o.rows; ++j)
      for (int i = 0; i < o.columns; ++i) {
        const cv::Point2f p = corners[static_cast<std::size_t>(j * o.columns + i)];
        if (i + 1 < o.columns)
          nearest = std::min(nearest, cv::norm(corners[static_cast<std::size_t>(j * o.columns + i + 1)] - p));
        if (j + 1 < o.rows)
          nearest = std::min(nearest, cv::norm(corners[static_cast<std::size_t>((j + 1) * o.columns + i)] - p));
      }
    const int half = std::clamp(static_cast<int>(0.5 * nearest) - 1, 2, 11);
    cv::cornerSubPix(g, corners, cv::Size(half, half), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
    image_points.push_back(corners);
    object_points.push_back(object);
  }
  return solve(std::move(r), object_points, image_points, size, o, "chessboard");
}

}  // namespace

IntrinsicsResult calibrate_intrinsics(std::span<const Frame> frames, std::span<const std::string> names,
                                      const ChessboardOptions& o) {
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
