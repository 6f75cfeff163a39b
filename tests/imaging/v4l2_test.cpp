// The V4L2 driver's logic through its system-call seam (a scripted device), and on a real
// device node where one exists.

#include "gonio/imaging/v4l2_camera.h"

#include <linux/videodev2.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <deque>
#include <filesystem>
#include <map>
#include <utility>

#include <gtest/gtest.h>

namespace gonio::drivers {
namespace {

// A capture device in memory: GREY, Y16, RGGB16 and RGB24 (or only YUYV), four mmap buffers;
// frames filled on demand with x + y + 100 sequence (+ the channel for RGB); a frame can be flagged
// damaged; a poll can time out; buffers can come too small.
struct FakeDevice : V4l2Io {
  bool offers_mono = true;
  bool short_buffers = false;
  static int bytes(std::uint32_t f) { return f == V4L2_PIX_FMT_Y16 || f == V4L2_PIX_FMT_SRGGB16 ? 2 : 1; }
  static int channels(std::uint32_t f) { return f == V4L2_PIX_FMT_RGB24 ? 3 : 1; }
  std::uint32_t width = 32, height = 16, pixelformat = V4L2_PIX_FMT_YUYV;
  std::map<std::uint32_t, std::int32_t> controls;
  std::vector<std::vector<std::uint8_t>> memory;
  std::deque<std::uint32_t> queued, filled;
  std::uint32_t sequence = 0;
  int damaged_next = 0;  // how many of the next frames arrive damaged
  bool silent = false;   // poll() times out
  int stale = 0;         // frames already filled when capture() begins

  int open(const char*) override { return 3; }
  int close(int) override { return 0; }
  void* mmap(std::size_t length, int, off_t offset) override {
    auto& m = memory.at(static_cast<std::size_t>(offset));
    m.resize(length);
    return m.data();
  }
  int munmap(void*, std::size_t) override { return 0; }
  void fill_one() {
    if (queued.empty()) return;
    const std::uint32_t i = queued.front();
    queued.pop_front();
    const int bpp = bytes(pixelformat), ch = channels(pixelformat);
    for (std::uint32_t y = 0; y < height; ++y)
      for (std::uint32_t x = 0; x < width; ++x)
        for (int c = 0; c < ch; ++c) {
          const std::uint16_t v = static_cast<std::uint16_t>(x + y + 100 * sequence + c);
          const std::size_t at = ((y * width + x) * ch + c) * bpp;
          if (at + bpp > memory[i].size()) continue;  // a short buffer holds what fits
          auto* p = &memory[i][at];
          p[0] = v & 0xff;
          if (bpp == 2) p[1] = v >> 8;
        }
    filled.push_back(i | (damaged_next > 0 ? 0x100u : 0u) | (sequence++ << 16));
    if (damaged_next > 0) --damaged_next;
  }
  int poll(int, int) override {
    if (silent) return 0;
    if (filled.empty()) fill_one();
    return 1;
  }
  int ioctl(int, unsigned long request, void* arg) override {
    switch (request) {
      case VIDIOC_QUERYCAP: {
        auto* c = static_cast<v4l2_capability*>(arg);
        std::memset(c, 0, sizeof *c);
        c->capabilities = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
        return 0;
      }
      case VIDIOC_G_FMT:
      case VIDIOC_S_FMT: {
        auto* f = static_cast<v4l2_format*>(arg);
        if (request == VIDIOC_S_FMT) {
          const auto want = f->fmt.pix.pixelformat;
          if (offers_mono && (want == V4L2_PIX_FMT_GREY || want == V4L2_PIX_FMT_Y16 || want == V4L2_PIX_FMT_SRGGB16 ||
                              want == V4L2_PIX_FMT_RGB24))
            pixelformat = want;
          width = f->fmt.pix.width ? f->fmt.pix.width : width;
          height = f->fmt.pix.height ? f->fmt.pix.height : height;
        }
        f->fmt.pix.pixelformat = pixelformat;
        f->fmt.pix.width = width;
        f->fmt.pix.height = height;
        f->fmt.pix.bytesperline = width * bytes(pixelformat) * channels(pixelformat);
        return 0;
      }
      case VIDIOC_S_CTRL: {
        auto* c = static_cast<v4l2_control*>(arg);
        controls[c->id] = c->value;
        return 0;
      }
      case VIDIOC_REQBUFS: {
        auto* r = static_cast<v4l2_requestbuffers*>(arg);
        memory.assign(r->count, {});
        queued.clear();
        filled.clear();
        return 0;
      }
      case VIDIOC_QUERYBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        b->length = width * height * bytes(pixelformat) * channels(pixelformat) - (short_buffers ? width : 0);
        b->m.offset = b->index;
        return 0;
      }
      case VIDIOC_QBUF:
        queued.push_back(static_cast<v4l2_buffer*>(arg)->index);
        return 0;
      case VIDIOC_DQBUF: {
        if (stale > 0) {  // frames that arrived before; damage applies to what follows them
          const int damage = std::exchange(damaged_next, 0);
          for (; stale > 0; --stale) fill_one();
          damaged_next = damage;
        }
        if (filled.empty()) {
          errno = EAGAIN;
          return -1;
        }
        auto* b = static_cast<v4l2_buffer*>(arg);
        const std::uint32_t e = filled.front();
        filled.pop_front();
        b->index = e & 0xff;
        b->flags = (e & 0x100u) ? V4L2_BUF_FLAG_ERROR : 0;
        b->sequence = e >> 16;
        return 0;
      }
      case VIDIOC_STREAMON:
      case VIDIOC_STREAMOFF:
        return 0;
    }
    errno = ENOTTY;
    return -1;
  }
};

TEST(V4l2Camera, NegotiatesMonoFormatsAndManualExposure) {
  auto dev = std::make_shared<FakeDevice>();
  auto cam = open_v4l2_camera("/dev/video-fake", dev);
  EXPECT_EQ(dev->pixelformat, V4L2_PIX_FMT_Y16);  // Mono16 by default
  cam->set_exposure(0.0125);
  EXPECT_EQ(dev->controls[V4L2_CID_EXPOSURE_AUTO], V4L2_EXPOSURE_MANUAL);
  EXPECT_EQ(dev->controls[V4L2_CID_EXPOSURE_ABSOLUTE], 125);  // 100 us units
  cam->set_region({0, 0, 20, 10});
  const Frame f = cam->capture(1.0);
  ASSERT_EQ(f.width, 20);
  ASSERT_EQ(f.height, 10);
  EXPECT_EQ(f.pixels[3 * 20 + 7], 3 + 7 + 100 * f.frame_id);
  EXPECT_DOUBLE_EQ(f.exposure, 0.0125);
  cam->set_format(PixelFormat::mono8);
  EXPECT_EQ(dev->pixelformat, V4L2_PIX_FMT_GREY);
  EXPECT_EQ(cam->capture(1.0).format, PixelFormat::mono8);
  EXPECT_THROW(cam->set_region({4, 0, 8, 8}), CameraError);
}

TEST(V4l2Camera, NegotiatesMosaicAndRgbFormats) {
  auto dev = std::make_shared<FakeDevice>();
  auto cam = open_v4l2_camera("/dev/video-fake", dev);
  cam->set_format(PixelFormat::bayer_rg16);
  EXPECT_EQ(dev->pixelformat, V4L2_PIX_FMT_SRGGB16);
  Frame f = cam->capture(1.0);
  EXPECT_EQ(f.format, PixelFormat::bayer_rg16);
  ASSERT_EQ(f.pixels.size(), 32u * 16u);
  EXPECT_EQ(f.pixels[5 * 32 + 9], 5 + 9 + 100 * f.frame_id);
  cam->set_format(PixelFormat::rgb8);
  EXPECT_EQ(dev->pixelformat, V4L2_PIX_FMT_RGB24);
  f = cam->capture(1.0);
  ASSERT_EQ(f.pixels.size(), 32u * 16u * 3u);
  for (int c = 0; c < 3; ++c) EXPECT_EQ(f.pixels[(2 * 32 + 3) * 3 + c], (2 + 3 + 100 * f.frame_id + c) & 0xff);
  // A format the device does not give is named; so is one V4L2 has no code for.
  try {
    cam->set_format(PixelFormat::bayer_gb8);
    FAIL() << "accepted GBRG";
  } catch (const CameraError& e) {
    EXPECT_NE(std::string(e.what()).find("offers RGB3 instead of GBRG"), std::string::npos) << e.what();
  }
  EXPECT_EQ(cam->capture(1.0).format, PixelFormat::rgb8);  // still streaming as before
  try {
    cam->set_format(PixelFormat::rgb16);
    FAIL() << "accepted RGB16";
  } catch (const CameraError& e) {
    EXPECT_STREQ(e.what(), "V4L2 has no RGB16 format");
  }
  // A buffer too small for the format is an error, not a read past its end.
  dev->short_buffers = true;
  cam->set_format(PixelFormat::mono16);
  try {
    cam->capture(1.0);
    FAIL() << "read a short buffer";
  } catch (const CameraError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot hold 32 x 16 Mono16"), std::string::npos) << e.what();
  }
}

TEST(V4l2Camera, RefusesADeviceWithoutMonoFormats) {
  auto dev = std::make_shared<FakeDevice>();
  dev->offers_mono = false;
  try {
    open_v4l2_camera("/dev/video-fake", dev);
    FAIL() << "opened";
  } catch (const CameraError& e) {
    EXPECT_NE(std::string(e.what()).find("offers YUYV instead of Y16"), std::string::npos) << e.what();
  }
}

TEST(V4l2Camera, SkipsDamagedAndStaleFramesAndTimesOut) {
  auto dev = std::make_shared<FakeDevice>();
  auto cam = open_v4l2_camera("/dev/video-fake", dev);
  dev->stale = 2;         // two frames were waiting before the call: not this capture's
  dev->damaged_next = 1;  // and the next one arrives damaged
  const Frame f = cam->capture(1.0);
  EXPECT_EQ(f.frame_id, 3u);  // 0, 1 stale; 2 damaged; 3 is the one
  dev->silent = true;
  EXPECT_THROW(cam->capture(0.05), CameraError);
  dev->silent = false;
  EXPECT_GT(cam->capture(1.0).frame_id, f.frame_id);
}

TEST(V4l2Camera, OpensARealDeviceWhereThereIsOne) {
  std::string node;
  for (int i = 0; i < 8 && node.empty(); ++i)
    if (std::filesystem::exists("/dev/video" + std::to_string(i))) node = "/dev/video" + std::to_string(i);
  if (node.empty()) GTEST_SKIP() << "no /dev/video* on this machine";
  try {
    auto cam = open_v4l2_camera(node);
    EXPECT_EQ(cam->id(), node);
  } catch (const CameraError& e) {
    // A device without GREY/Y16 or streaming says so by name.
    EXPECT_NE(std::string(e.what()).find(node), std::string::npos) << e.what();
  }
  EXPECT_THROW(open_v4l2_camera("/dev/video-none-such"), CameraError);
}

}  // namespace
}  // namespace gonio::drivers
