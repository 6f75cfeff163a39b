#include "gonio/sim/virtual_gige_camera.h"

#include <arv.h>

#include <cstring>
#include <optional>
#include <stdexcept>
#include <vector>

namespace gonio::sim {

namespace {
std::optional<drivers::PixelFormat> gonio_format(ArvPixelFormat f) {
  switch (f) {
    case ARV_PIXEL_FORMAT_MONO_8:
      return drivers::PixelFormat::mono8;
    case ARV_PIXEL_FORMAT_MONO_16:
      return drivers::PixelFormat::mono16;
    case ARV_PIXEL_FORMAT_BAYER_RG_8:
      return drivers::PixelFormat::bayer_rg8;
    case ARV_PIXEL_FORMAT_BAYER_GR_8:
      return drivers::PixelFormat::bayer_gr8;
    case ARV_PIXEL_FORMAT_BAYER_GB_8:
      return drivers::PixelFormat::bayer_gb8;
    case ARV_PIXEL_FORMAT_BAYER_BG_8:
      return drivers::PixelFormat::bayer_bg8;
    case ARV_PIXEL_FORMAT_RGB_8_PACKED:
      return drivers::PixelFormat::rgb8;
    default:
      return std::nullopt;
  }
}
}  // namespace

struct VirtualGigECamera::Impl {
  std::string serial;
  FrameSource source;
  ArvGvFakeCamera* camera = nullptr;
  std::vector<std::uint16_t> scratch;

  // Aravis calls this on its own thread for every frame it sends.
  static void fill(ArvBuffer* buffer, void* self, guint32 exposure_us, guint32 gain, ArvPixelFormat format) {
    auto* m = static_cast<Impl*>(self);
    gint x, y, w, h;
    arv_buffer_get_image_region(buffer, &x, &y, &w, &h);
    std::size_t size = 0;
    auto* data = static_cast<std::uint8_t*>(const_cast<void*>(arv_buffer_get_data(buffer, &size)));
    const auto f = gonio_format(format);
    if (!f) return;  // a format gonio does not read: the frame stays as Aravis made it
    const std::size_t n = static_cast<std::size_t>(w) * h * drivers::channels(*f);
    m->scratch.assign(n, 0);
    m->source(w, h, exposure_us * 1e-6, static_cast<double>(gain), *f, m->scratch.data());
    // Aravis reports no size here: the frame is width x height x bytes per pixel.
    if (drivers::bits_per_value(*f) == 16) {
      std::memcpy(data, m->scratch.data(), 2 * n);
    } else {
      for (std::size_t i = 0; i < n; ++i) data[i] = static_cast<std::uint8_t>(m->scratch[i]);
    }
  }

  void start() {
    camera = arv_gv_fake_camera_new("lo", serial.c_str());
    if (!camera || !arv_gv_fake_camera_is_running(camera))
      throw std::runtime_error("cannot serve a GigE Vision camera on the loopback interface");
    arv_fake_camera_set_fill_pattern(arv_gv_fake_camera_get_fake_camera(camera), &Impl::fill, this);
  }

  void stop() {
    if (camera) g_object_unref(camera);
    camera = nullptr;
  }
};

VirtualGigECamera::VirtualGigECamera(std::string serial, FrameSource source) : impl_(std::make_unique<Impl>()) {
  impl_->serial = std::move(serial);
  impl_->source = std::move(source);
  impl_->start();
}

VirtualGigECamera::~VirtualGigECamera() {
  impl_->stop();
}

std::string VirtualGigECamera::aravis_id() const {
  return "Aravis-Fake-" + impl_->serial;
}
void VirtualGigECamera::unplug() {
  impl_->stop();
}
void VirtualGigECamera::plug_in() {
  if (!impl_->camera) impl_->start();
}

}  // namespace gonio::sim
