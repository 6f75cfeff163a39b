#pragma once
// A camera's intrinsics and lens distortion from photographs of a chessboard (OpenCV's
// calibrateCamera) or a ChArUco board (a chessboard with ArUco markers in its white squares,
// found even where part of it is out of view or in shadow), in gonio's pixel convention
// (centres at +0.5; OpenCV puts them at 0).

#include <span>
#include <string>
#include <vector>

#include "gonio/imaging/camera.h"

namespace gonio::drivers {

struct ChessboardOptions {
  bool charuco = false;
  // A chessboard's inner corners; a ChArUco board's squares (OpenCV's squaresX, squaresY).
  int columns = 9, rows = 6;
  double square = 0.025;              // metres between corners
  double marker = 0.0;                // ChArUco: the markers' side, metres (< square)
  std::string dictionary = "4x4_50";  // ChArUco: the markers' ArUco dictionary, as OpenCV's DICT_4X4_50 ...
  bool fix_aspect_ratio = false;      // fx = fy (OpenCV's CALIB_FIX_ASPECT_RATIO)
  std::string validate() const;
};

struct IntrinsicsResult {
  CameraCalibration camera;  // counts_per_radiance left 0: a chessboard says nothing of it
  double rms = 0.0;          // reprojection error over every corner, pixels
  std::vector<double> per_view_rms;
  int used = 0;                       // images whose board was found
  std::vector<std::string> rejected;  // the others, each saying why
};

// Grey frames of one camera, each named for the messages. Throws CameraError naming the problem
// where fewer than three boards are found (a ChArUco board counts with six corners or more) or
// the images differ in size.
IntrinsicsResult calibrate_intrinsics(std::span<const Frame> frames, std::span<const std::string> names,
                                      const ChessboardOptions& options);
// The same from image files (PNG, JPEG, ...).
IntrinsicsResult calibrate_intrinsics(std::span<const std::string> image_files, const ChessboardOptions& options);

}  // namespace gonio::drivers
