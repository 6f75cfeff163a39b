#include "gonio/fit/image_files.h"

#include <cstdio>
#include <memory>
#include <stdexcept>

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <png.h>

namespace gonio::fit {

void write_png(const std::string& path, int width, int height, int channels, int depth, const void* samples) {
  std::unique_ptr<FILE, int (*)(FILE*)> file(std::fopen(path.c_str(), "wb"), &std::fclose);
  if (!file) throw std::runtime_error("cannot write '" + path + "'");
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!info) {
    png_destroy_write_struct(&png, nullptr);
    throw std::runtime_error("cannot write '" + path + "': out of memory");
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    throw std::runtime_error("cannot write '" + path + "'");
  }
  png_init_io(png, file.get());
  png_set_IHDR(png, info, width, height, depth, channels == 3 ? PNG_COLOR_TYPE_RGB : PNG_COLOR_TYPE_GRAY,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  if (depth == 16) png_set_swap(png);  // PNG stores 16-bit samples big-endian
  const std::size_t row = static_cast<std::size_t>(width) * channels * (depth / 8);
  for (int y = 0; y < height; ++y)
    png_write_row(png, const_cast<png_bytep>(static_cast<const png_byte*>(samples) + y * row));
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
}

void write_exr(const std::string& path, int width, int height,
               const std::vector<std::pair<std::string, const float*>>& channels) {
  try {
    Imf::Header header(width, height);
    Imf::FrameBuffer frame;
    for (const auto& [name, data] : channels) {
      header.channels().insert(name, Imf::Channel(Imf::FLOAT));
      frame.insert(name, Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(const_cast<float*>(data)), sizeof(float),
                                    sizeof(float) * width));
    }
    Imf::OutputFile out(path.c_str(), header);
    out.setFrameBuffer(frame);
    out.writePixels(height);
  } catch (const std::exception& e) {
    throw std::runtime_error("cannot write '" + path + "': " + e.what());
  }
}

const std::vector<float>* ExrImage::find(const std::string& name) const {
  for (const auto& [n, v] : channels)
    if (n == name) return &v;
  return nullptr;
}

ExrImage read_exr(const std::string& path) {
  try {
    Imf::InputFile in(path.c_str());
    const Imath::Box2i box = in.header().dataWindow();
    ExrImage out;
    out.width = box.max.x - box.min.x + 1;
    out.height = box.max.y - box.min.y + 1;
    if (out.width < 1 || out.height < 1 || out.width > 65536 || out.height > 65536)
      throw std::runtime_error("an image of " + std::to_string(out.width) + " x " + std::to_string(out.height) +
                               " pixels");
    Imf::FrameBuffer frame;
    const std::size_t n = static_cast<std::size_t>(out.width) * out.height;
    for (auto it = in.header().channels().begin(); it != in.header().channels().end(); ++it)
      out.channels.emplace_back(it.name(), std::vector<float>(n));
    for (auto& [name, data] : out.channels) {
      char* origin =
          reinterpret_cast<char*>(data.data()) -
          (static_cast<std::ptrdiff_t>(box.min.y) * out.width + box.min.x) * static_cast<std::ptrdiff_t>(sizeof(float));
      frame.insert(name, Imf::Slice(Imf::FLOAT, origin, sizeof(float), sizeof(float) * out.width));
    }
    in.setFrameBuffer(frame);
    in.readPixels(box.min.y, box.max.y);
    return out;
  } catch (const std::exception& e) {
    throw std::runtime_error("cannot read '" + path + "': " + e.what());
  }
}

}  // namespace gonio::fit
