#pragma once
// Colour from a Bayer mosaic. Every site keeps its own value and takes each missing colour as the
// mean of the sites of that colour among its eight neighbours (bilinear; edges mirrored). The
// values are linear in light — raw counts or radiance — which is what makes the mean right.

#include <span>
#include <vector>

#include "gonio/imaging/camera.h"

namespace gonio::drivers {

// width x height x 3 values, RGB interleaved. Throws CameraError where `pattern` is not a
// mosaic or the sizes disagree.
std::vector<float> demosaic(std::span<const float> mosaic, int width, int height, PixelFormat pattern);

// The frame as RGB of the same depth: a mosaic demosaiced, grey repeated in each channel.
Frame to_rgb(const Frame& frame);

}  // namespace gonio::drivers
