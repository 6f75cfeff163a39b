#pragma once
// A camera served over real GigE Vision on loopback (Aravis's fake camera), its frames filled by
// a function: the virtual camera renders through this, and the Aravis driver is tested on it.

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "gonio/imaging/camera.h"

namespace gonio::sim {

// Fills width x height x channels(format) values (at most 2^bits - 1, RGB interleaved) for an
// exposure, a gain and the pixel format a client asked for: Mono8/16, BayerRG8/GR8/GB8/BG8 or
// RGB8, which Aravis's fake camera offers.
using FrameSource = std::function<void(int width, int height, double exposure_seconds, double gain,
                                       drivers::PixelFormat format, std::uint16_t* values)>;

class VirtualGigECamera {
 public:
  // Starts serving on the loopback interface. Throws std::runtime_error.
  VirtualGigECamera(std::string serial, FrameSource source);
  ~VirtualGigECamera();
  VirtualGigECamera(const VirtualGigECamera&) = delete;
  VirtualGigECamera& operator=(const VirtualGigECamera&) = delete;

  // The id Aravis finds it by.
  std::string aravis_id() const;
  // Unplugs it (no more answers, no frames) or plugs it back in.
  void unplug();
  void plug_in();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gonio::sim
