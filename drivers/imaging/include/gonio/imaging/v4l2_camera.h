#pragma once
// Video4Linux2 cameras: mmap streaming, format negotiation (GREY / Y16), manual exposure with
// auto-exposure off, damaged frames skipped. The system calls go through V4l2Io so the logic
// is tested without a device.

#include <sys/types.h>
#include <cstddef>
#include <memory>
#include <string>

#include "gonio/imaging/camera.h"

namespace gonio::drivers {

class V4l2Io {
 public:
  virtual ~V4l2Io() = default;
  virtual int open(const char* path) = 0;  // fd, or -1 with errno set
  virtual int close(int fd) = 0;
  virtual int ioctl(int fd, unsigned long request, void* arg) = 0;   // 0, or -1 with errno set
  virtual void* mmap(std::size_t length, int fd, off_t offset) = 0;  // nullptr on failure
  virtual int munmap(void* address, std::size_t length) = 0;
  virtual int poll(int fd, int timeout_ms) = 0;  // > 0 when a frame is ready, 0 on timeout
};

std::shared_ptr<V4l2Io> system_v4l2_io();

// Opens a capture device ("/dev/video0"). Throws CameraError naming the device and the problem.
std::unique_ptr<Camera> open_v4l2_camera(const std::string& path, std::shared_ptr<V4l2Io> io = system_v4l2_io());

}  // namespace gonio::drivers
