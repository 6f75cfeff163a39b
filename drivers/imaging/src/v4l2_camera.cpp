#include "gonio/imaging/v4l2_camera.h"

#include "gonio/base/log.h"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <utility>
#include <vector>

namespace gonio::drivers {

namespace {

class SystemIo final : public V4l2Io {
 public:
  int open(const char* path) override { return ::open(path, O_RDWR | O_NONBLOCK); }
  int close(int fd) override { return ::close(fd); }
  int ioctl(int fd, unsigned long request, void* arg) override {
    int rc;
    do rc = ::ioctl(fd, request, arg);
    while (rc == -1 && errno == EINTR);
    return rc;
  }
  void* mmap(std::size_t length, int fd, off_t offset) override {
    void* p = ::mmap(nullptr, length, PROT_READ | PROT_WRITE, MAP_SHARED, fd, offset);
    return p == MAP_FAILED ? nullptr : p;
  }
  int munmap(void* address, std::size_t length) override { return ::munmap(address, length); }
  int poll(int fd, int timeout_ms) override {
    pollfd p{fd, POLLIN, 0};
    return ::poll(&p, 1, timeout_ms);
  }
};

std::string fourcc(std::uint32_t f) {
  std::string s(4, ' ');
  for (int i = 0; i < 4; ++i) s[i] = static_cast<char>((f >> (8 * i)) & 0xff);
  return s;
}

// The V4L2 format that carries a pixel format (0: none does).
std::uint32_t fourcc_of(PixelFormat f) {
  switch (f) {
    case PixelFormat::mono8:
      return V4L2_PIX_FMT_GREY;
    case PixelFormat::mono16:
      return V4L2_PIX_FMT_Y16;
    case PixelFormat::bayer_rg8:
      return V4L2_PIX_FMT_SRGGB8;
    case PixelFormat::bayer_gr8:
      return V4L2_PIX_FMT_SGRBG8;
    case PixelFormat::bayer_gb8:
      return V4L2_PIX_FMT_SGBRG8;
    case PixelFormat::bayer_bg8:
      return V4L2_PIX_FMT_SBGGR8;
    case PixelFormat::bayer_rg16:
      return V4L2_PIX_FMT_SRGGB16;
    case PixelFormat::bayer_gr16:
      return V4L2_PIX_FMT_SGRBG16;
    case PixelFormat::bayer_gb16:
      return V4L2_PIX_FMT_SGBRG16;
    case PixelFormat::bayer_bg16:
      return V4L2_PIX_FMT_SBGGR16;
    case PixelFormat::rgb8:
      return V4L2_PIX_FMT_RGB24;
    case PixelFormat::rgb16:
      return 0;
  }
  return 0;
}

class V4l2Camera final : public Camera {
 public:
  V4l2Camera(std::string path, std::shared_ptr<V4l2Io> io) : path_(std::move(path)), io_(std::move(io)) { open(); }
  ~V4l2Camera() override { close(); }

  std::string id() const override { return path_; }

  void set_exposure(double seconds) override {
    if (!(seconds > 0) || !std::isfinite(seconds))
      throw CameraError("the exposure must be a positive number of seconds");
    control(V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_MANUAL, "turning auto-exposure off");
    // V4L2's absolute exposure counts 100 microseconds.
    control(V4L2_CID_EXPOSURE_ABSOLUTE, std::max(1l, std::lround(seconds * 1e4)), "setting the exposure");
    exposure_ = std::max(1l, std::lround(seconds * 1e4)) * 1e-4;
  }

  void set_gain(double gain) override {
    if (!std::isfinite(gain)) throw CameraError("the gain must be a finite number");
    control(V4L2_CID_GAIN, std::lround(gain), "setting the gain");  // in the device's own units
    gain_ = std::lround(gain);
  }

  void set_format(PixelFormat f) override {
    if (!fourcc_of(f)) throw CameraError(std::string("V4L2 has no ") + to_string(f) + " format");
    const PixelFormat before = std::exchange(format_, f);
    try {
      negotiate();
    } catch (const CameraError&) {
      format_ = before;  // streaming again as it was, if the device still lets it
      try {
        negotiate();
      } catch (const CameraError& e) {
        base::logger("camera")->error("{}: the format it had could not be restored either: {}", path_, e.what());
      }
      throw;
    }
  }

  void set_region(const Region& r) override {
    if (r.x != 0 || r.y != 0) throw CameraError(path_ + ": V4L2 capture takes a frame size, not an offset");
    width_ = r.width;
    height_ = r.height;
    negotiate();
  }

  Frame capture(double timeout) override {
    // No software trigger in V4L2: drop what was already queued, so the frame is taken after
    // this call, then wait for the next good one.
    v4l2_buffer b{};
    while (dequeue(b)) requeue(b);
    const int wait_ms = static_cast<int>(std::lround(timeout * 1000));
    for (;;) {
      const int ready = io_->poll(fd_, wait_ms);
      if (ready == 0) throw CameraError("no frame from " + path_ + " within " + std::to_string(timeout) + " s");
      if (ready < 0) throw CameraError(path_ + ": waiting for a frame failed: " + std::strerror(errno));
      if (!dequeue(b)) continue;
      if (b.flags & V4L2_BUF_FLAG_ERROR) {  // damaged in transfer: skip it
        requeue(b);
        continue;
      }
      Frame f;
      f.width = static_cast<int>(fmt_.fmt.pix.width);
      f.height = static_cast<int>(fmt_.fmt.pix.height);
      f.format = format_;
      f.exposure = exposure_;
      f.gain = gain_;
      f.frame_id = b.sequence;
      f.timestamp = b.timestamp.tv_sec + 1e-6 * b.timestamp.tv_usec;
      const std::size_t per_row = static_cast<std::size_t>(f.width) * channels(format_);
      const std::size_t row = fmt_.fmt.pix.bytesperline;
      const bool deep = bits_per_value(format_) == 16;
      const std::size_t needed = f.height < 1 ? 0 : row * (f.height - 1) + per_row * (deep ? 2 : 1);
      if (needed == 0 || buffers_[b.index].second < needed) {
        requeue(b);
        throw CameraError(path_ + ": a buffer of " + std::to_string(buffers_[b.index].second) + " bytes cannot hold " +
                          std::to_string(f.width) + " x " + std::to_string(f.height) + " " + to_string(format_));
      }
      f.pixels.resize(per_row * f.height);
      const auto* data = static_cast<const std::uint8_t*>(buffers_[b.index].first);
      for (int y = 0; y < f.height; ++y)
        for (std::size_t i = 0; i < per_row; ++i) {
          const std::uint8_t* p = data + y * row + (deep ? 2 * i : i);  // V4L2's 16-bit formats are little-endian
          f.pixels[y * per_row + i] = deep ? static_cast<std::uint16_t>(p[0] | (p[1] << 8)) : p[0];
        }
      requeue(b);
      return f;
    }
  }

  void reconnect() override {
    close();
    open();
  }

 private:
  [[noreturn]] void fail(const std::string& what) const {
    throw CameraError(path_ + ": " + what + " failed: " + std::strerror(errno));
  }

  void control(std::uint32_t id, long value, const char* what) {
    v4l2_control c{};
    c.id = id;
    c.value = static_cast<std::int32_t>(value);
    if (io_->ioctl(fd_, VIDIOC_S_CTRL, &c) < 0) fail(what);
  }

  void open() {
    fd_ = io_->open(path_.c_str());
    if (fd_ < 0) throw CameraError("cannot open camera '" + path_ + "': " + std::strerror(errno));
    v4l2_capability cap{};
    if (io_->ioctl(fd_, VIDIOC_QUERYCAP, &cap) < 0) fail("querying the device");
    const std::uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
    if (!(caps & V4L2_CAP_VIDEO_CAPTURE)) throw CameraError(path_ + " is not a video capture device");
    if (!(caps & V4L2_CAP_STREAMING)) throw CameraError(path_ + " cannot stream (no mmap I/O)");
    negotiate();
  }

  void stop_stream() {
    if (fd_ < 0) return;
    if (streaming_) {
      int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      io_->ioctl(fd_, VIDIOC_STREAMOFF, &type);
      streaming_ = false;
    }
    for (auto& [p, len] : buffers_) io_->munmap(p, len);
    buffers_.clear();
    v4l2_requestbuffers req{};
    req.count = 0;
    req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    req.memory = V4L2_MEMORY_MMAP;
    io_->ioctl(fd_, VIDIOC_REQBUFS, &req);
  }

  // Sets the format and (re)starts streaming with mmap buffers.
  void negotiate() {
    stop_stream();
    fmt_ = {};
    fmt_.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (io_->ioctl(fd_, VIDIOC_G_FMT, &fmt_) < 0) fail("reading the format");
    const std::uint32_t want = fourcc_of(format_);
    fmt_.fmt.pix.pixelformat = want;
    if (width_ > 0) fmt_.fmt.pix.width = width_;
    if (height_ > 0) fmt_.fmt.pix.height = height_;
    fmt_.fmt.pix.field = V4L2_FIELD_NONE;
    if (io_->ioctl(fd_, VIDIOC_S_FMT, &fmt_) < 0) fail("setting the format");
    if (fmt_.fmt.pix.pixelformat != want)
      throw CameraError(path_ + " offers " + fourcc(fmt_.fmt.pix.pixelformat) + " instead of " + fourcc(want));
    if (fmt_.fmt.pix.bytesperline == 0)
      fmt_.fmt.pix.bytesperline = fmt_.fmt.pix.width * channels(format_) * bits_per_value(format_) / 8;

    v4l2_requestbuffers req{};
    req.count = 4;
    req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    req.memory = V4L2_MEMORY_MMAP;
    if (io_->ioctl(fd_, VIDIOC_REQBUFS, &req) < 0) fail("requesting buffers");
    if (req.count < 2) throw CameraError(path_ + " gives fewer than two buffers");
    for (std::uint32_t i = 0; i < req.count; ++i) {
      v4l2_buffer b{};
      b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      b.memory = V4L2_MEMORY_MMAP;
      b.index = i;
      if (io_->ioctl(fd_, VIDIOC_QUERYBUF, &b) < 0) fail("querying a buffer");
      void* p = io_->mmap(b.length, fd_, b.m.offset);
      if (!p) fail("mapping a buffer");
      buffers_.emplace_back(p, b.length);
      if (io_->ioctl(fd_, VIDIOC_QBUF, &b) < 0) fail("queueing a buffer");
    }
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (io_->ioctl(fd_, VIDIOC_STREAMON, &type) < 0) fail("starting the stream");
    streaming_ = true;
  }

  // A filled buffer, if one is ready.
  bool dequeue(v4l2_buffer& b) {
    b = {};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    if (io_->ioctl(fd_, VIDIOC_DQBUF, &b) == 0) return true;
    if (errno == EAGAIN) return false;
    fail("taking a frame");
  }

  void requeue(v4l2_buffer& b) {
    if (io_->ioctl(fd_, VIDIOC_QBUF, &b) < 0) fail("requeueing a buffer");
  }

  void close() {
    stop_stream();
    if (fd_ >= 0) io_->close(fd_);
    fd_ = -1;
  }

  std::string path_;
  std::shared_ptr<V4l2Io> io_;
  int fd_ = -1;
  v4l2_format fmt_{};
  std::vector<std::pair<void*, std::size_t>> buffers_;
  bool streaming_ = false;
  PixelFormat format_ = PixelFormat::mono16;
  int width_ = 0, height_ = 0;
  double exposure_ = 0, gain_ = 0;
};

}  // namespace

std::shared_ptr<V4l2Io> system_v4l2_io() {
  return std::make_shared<SystemIo>();
}

std::unique_ptr<Camera> open_v4l2_camera(const std::string& path, std::shared_ptr<V4l2Io> io) {
  return std::make_unique<V4l2Camera>(path, std::move(io));
}

}  // namespace gonio::drivers
