// Response curves of non-linear cameras, through OpenCV's photo module (kept out of headers).
#include <algorithm>

#include <opencv2/photo.hpp>

#include "gonio/imaging/hdr.h"

namespace gonio::drivers {

std::vector<float> calibrate_response(std::span<const Frame> bracket) {
  if (bracket.size() < 2) throw CameraError("response: needs at least two exposures of the scene");
  const Frame& first = bracket.front();
  if (bits_per_value(first.format) != 8)
    throw CameraError(std::string("response: ") + to_string(first.format) +
                      " is 16-bit; a camera with 16-bit output is linear (calibrate 8-bit frames)");
  const int ch = channels(first.format);
  std::vector<cv::Mat> images;
  std::vector<float> times;
  for (const Frame& f : bracket) {
    if (f.width != first.width || f.height != first.height || f.format != first.format ||
        f.pixels.size() != static_cast<std::size_t>(f.width) * f.height * ch)
      throw CameraError("response: the bracket's frames differ in size or format");
    if (!(f.exposure > 0)) throw CameraError("response: every frame needs a positive exposure");
    cv::Mat m(f.height, f.width, CV_8UC(ch));
    std::copy(f.pixels.begin(), f.pixels.end(), m.data);
    images.push_back(m);
    times.push_back(static_cast<float>(f.exposure));
  }
  // Samples on a grid, not drawn at random: the same bracket gives the same curve.
  cv::Mat curve;
  // 200 samples rather than OpenCV's 70: a bracket of a small or plain scene still pins the curve.
  cv::createCalibrateDebevec(200, 10.0f, false)->process(images, curve, times);
  std::vector<float> out(curve.ptr<float>(), curve.ptr<float>() + 256 * ch);
  // A response never falls; the fit can dip where few samples reach (near saturation).
  for (int c = 0; c < ch; ++c)
    for (int v = 1; v < 256; ++v) out[v * ch + c] = std::max(out[v * ch + c], out[(v - 1) * ch + c]);
  return out;
}

}  // namespace gonio::drivers
