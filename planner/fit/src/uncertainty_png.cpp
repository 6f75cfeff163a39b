#include "gonio/fit/uncertainty_png.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "gonio/fit/image_files.h"

namespace gonio::fit {

namespace {

// Matlab's jet colour map, t in [0, 1].
void jet(double t, unsigned char* rgb) {
  auto ch = [](double x) { return static_cast<unsigned char>(255.0 * std::clamp(1.5 - std::abs(x), 0.0, 1.0)); };
  rgb[0] = ch(4.0 * t - 3.0);
  rgb[1] = ch(4.0 * t - 2.0);
  rgb[2] = ch(4.0 * t - 1.0);
}

}  // namespace

void write_uncertainty_png(const std::string& path, const geometry::SurfaceAtlas& atlas,
                           const planner::UncertaintyField& field) {
  const int R = atlas.resolution;
  const int L = field.parameters();
  double lo = INFINITY, hi = -INFINITY;
  for (std::size_t i = 0; i < field.size(); ++i)
    if (field.rank(i) == L) {
      const double v = std::log10(field.uncertainty(i));
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  std::vector<unsigned char> rgb(static_cast<std::size_t>(R) * R * 3, 255);
  for (std::size_t i = 0; i < atlas.texels.size(); ++i) {
    const auto& t = atlas.texels[i];
    unsigned char* px = &rgb[(static_cast<std::size_t>(t.y) * R + t.x) * 3];
    if (field.rank(i) < L) {
      px[0] = px[1] = px[2] = 0;
    } else {
      const double v = std::log10(field.uncertainty(i));
      jet(hi > lo ? (v - lo) / (hi - lo) : 0.0, px);
    }
  }
  write_png(path, R, R, 3, 8, rgb.data());
}

}  // namespace gonio::fit
