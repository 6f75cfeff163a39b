#include <array>
#include <utility>

#include "gonio/device/pixel_format.h"

namespace gonio::drivers {

namespace {
constexpr std::array<std::pair<PixelFormat, const char*>, 12> kNames{{
    {PixelFormat::mono8, "Mono8"},
    {PixelFormat::mono16, "Mono16"},
    {PixelFormat::bayer_rg8, "BayerRG8"},
    {PixelFormat::bayer_gr8, "BayerGR8"},
    {PixelFormat::bayer_gb8, "BayerGB8"},
    {PixelFormat::bayer_bg8, "BayerBG8"},
    {PixelFormat::bayer_rg16, "BayerRG16"},
    {PixelFormat::bayer_gr16, "BayerGR16"},
    {PixelFormat::bayer_gb16, "BayerGB16"},
    {PixelFormat::bayer_bg16, "BayerBG16"},
    {PixelFormat::rgb8, "RGB8"},
    {PixelFormat::rgb16, "RGB16"},
}};
}  // namespace

const char* to_string(PixelFormat f) {
  for (const auto& [format, name] : kNames)
    if (format == f) return name;
  return "?";
}

std::optional<PixelFormat> pixel_format_named(std::string_view name) {
  for (const auto& [format, n] : kNames)
    if (name == n) return format;
  return std::nullopt;
}

int bits_per_value(PixelFormat f) {
  switch (f) {
    case PixelFormat::mono8:
    case PixelFormat::bayer_rg8:
    case PixelFormat::bayer_gr8:
    case PixelFormat::bayer_gb8:
    case PixelFormat::bayer_bg8:
    case PixelFormat::rgb8:
      return 8;
    default:
      return 16;
  }
}

int channels(PixelFormat f) {
  return f == PixelFormat::rgb8 || f == PixelFormat::rgb16 ? 3 : 1;
}

bool is_bayer(PixelFormat f) {
  return f != PixelFormat::mono8 && f != PixelFormat::mono16 && channels(f) == 1;
}

int bayer_colour(PixelFormat f, int x, int y) {
  // Colours of the 2 x 2 cell's sites (0,0) (1,0) (0,1) (1,1) for RG, GR, GB and BG.
  static constexpr int kCell[4][4] = {{0, 1, 1, 2}, {1, 0, 2, 1}, {1, 2, 0, 1}, {2, 1, 1, 0}};
  int pattern;
  switch (f) {
    case PixelFormat::bayer_rg8:
    case PixelFormat::bayer_rg16:
      pattern = 0;
      break;
    case PixelFormat::bayer_gr8:
    case PixelFormat::bayer_gr16:
      pattern = 1;
      break;
    case PixelFormat::bayer_gb8:
    case PixelFormat::bayer_gb16:
      pattern = 2;
      break;
    case PixelFormat::bayer_bg8:
    case PixelFormat::bayer_bg16:
      pattern = 3;
      break;
    default:
      return 1;  // not a mosaic: every site sees the whole spectrum
  }
  return kCell[pattern][(y & 1) * 2 + (x & 1)];
}

}  // namespace gonio::drivers
