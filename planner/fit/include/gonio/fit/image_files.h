#pragma once
// Writing images: PNG (grey or RGB, 8 or 16 bits) and OpenEXR (float channels).
// Each throws std::runtime_error naming the file when it cannot be written.

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace gonio::fit {

// channels: 1 (grey) or 3 (RGB); depth 8 or 16 (16: samples in host order, stored big-endian).
void write_png(const std::string& path, int width, int height, int channels, int depth, const void* samples);

// One float plane per named channel, each width x height, row 0 at the top.
void write_exr(const std::string& path, int width, int height,
               const std::vector<std::pair<std::string, const float*>>& channels);

// An EXR's float channels by name, each width x height, row 0 at the top. Throws
// std::runtime_error naming the file when it cannot be read.
struct ExrImage {
  int width = 0, height = 0;
  std::vector<std::pair<std::string, std::vector<float>>> channels;
  const std::vector<float>* find(const std::string& name) const;
};
ExrImage read_exr(const std::string& path);

}  // namespace gonio::fit
