#include "gonio/imaging/colour.h"

#include <cmath>

namespace gonio::drivers {

std::vector<float> demosaic(std::span<const float> mosaic, int width, int height, PixelFormat pattern) {
  if (!is_bayer(pattern)) throw CameraError(std::string("demosaic: ") + to_string(pattern) + " is not a Bayer mosaic");
  if (width < 2 || height < 2 || mosaic.size() != static_cast<std::size_t>(width) * height)
    throw CameraError("demosaic: the mosaic is not width x height (at least 2 x 2)");
  // Mirrored about the edge sites, which keeps each site's colour (the pattern repeats every 2).
  auto mirror = [](int i, int n) { return i < 0 ? -i : (i >= n ? 2 * n - 2 - i : i); };
  std::vector<float> rgb(mosaic.size() * 3);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      double sum[3] = {0, 0, 0};
      int count[3] = {0, 0, 0};
      const int own = bayer_colour(pattern, x, y);
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int sx = mirror(x + dx, width), sy = mirror(y + dy, height);
          const int c = bayer_colour(pattern, sx, sy);
          if (c == own && (dx || dy)) continue;
          sum[c] += mosaic[static_cast<std::size_t>(sy) * width + sx];
          ++count[c];
        }
      float* out = &rgb[(static_cast<std::size_t>(y) * width + x) * 3];
      for (int c = 0; c < 3; ++c) out[c] = static_cast<float>(sum[c] / count[c]);
    }
  return rgb;
}

Frame to_rgb(const Frame& f) {
  Frame out = f;
  const bool deep = bits_per_value(f.format) == 16;
  out.format = deep ? PixelFormat::rgb16 : PixelFormat::rgb8;
  if (channels(f.format) == 3) return out;
  const std::size_t n = static_cast<std::size_t>(f.width) * f.height;
  if (f.pixels.size() != n) throw CameraError("to_rgb: the frame's pixels do not match its size");
  out.pixels.resize(3 * n);
  if (!is_bayer(f.format)) {
    for (std::size_t i = 0; i < n; ++i) out.pixels[3 * i] = out.pixels[3 * i + 1] = out.pixels[3 * i + 2] = f.pixels[i];
    return out;
  }
  const std::vector<float> mosaic(f.pixels.begin(), f.pixels.end());
  const std::vector<float> rgb = demosaic(mosaic, f.width, f.height, f.format);
  for (std::size_t i = 0; i < rgb.size(); ++i) out.pixels[i] = static_cast<std::uint16_t>(std::lround(rgb[i]));
  return out;
}

}  // namespace gonio::drivers
