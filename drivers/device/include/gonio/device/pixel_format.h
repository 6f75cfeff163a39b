#pragma once
// A camera's pixel formats, by GenICam's names: what the rig file names and every camera driver
// delivers.

#include <optional>
#include <string_view>

namespace gonio::drivers {

// Raw layouts: grey; a Bayer mosaic, named (as GenICam does) by the colours of the top-left 2 x 2
// cell in reading order; or interleaved RGB. 8 or 16 bits per value.
enum class PixelFormat {
  mono8,
  mono16,
  bayer_rg8,
  bayer_gr8,
  bayer_gb8,
  bayer_bg8,
  bayer_rg16,
  bayer_gr16,
  bayer_gb16,
  bayer_bg16,
  rgb8,
  rgb16,
};
const char* to_string(PixelFormat f);  // GenICam's names: Mono8, BayerRG16, RGB8, ...
// The format of a GenICam name, or none.
std::optional<PixelFormat> pixel_format_named(std::string_view name);
int bits_per_value(PixelFormat f);  // 8 or 16
int channels(PixelFormat f);        // 3 for RGB, 1 otherwise
bool is_bayer(PixelFormat f);
// The colour (0 red, 1 green, 2 blue) the site at (x, y) of a Bayer mosaic records.
int bayer_colour(PixelFormat f, int x, int y);

}  // namespace gonio::drivers
