#include <arv.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "gonio/imaging/camera.h"

namespace gonio::drivers {

namespace {

// Takes a GError and throws it as a CameraError naming what failed.
void check(GError* error, const std::string& what) {
  if (!error) return;
  const std::string message = what + ": " + error->message;
  g_error_free(error);
  throw CameraError(message);
}

class AravisCamera final : public Camera {
 public:
  explicit AravisCamera(std::string id) : id_(std::move(id)) { open(); }
  ~AravisCamera() override { close(); }

  std::string id() const override { return id_; }

  void set_exposure(double seconds) override {
    if (!(seconds > 0) || !std::isfinite(seconds))
      throw CameraError("the exposure must be a positive number of seconds");
    GError* e = nullptr;
    arv_camera_set_exposure_time(camera_, seconds * 1e6, &e);
    check(e, "setting the exposure of " + id_);
    exposure_ = seconds;
  }

  void set_gain(double db) override {
    if (!std::isfinite(db)) throw CameraError("the gain must be a finite number of dB");
    GError* e = nullptr;
    arv_camera_set_gain(camera_, db, &e);
    check(e, "setting the gain of " + id_);
    gain_ = db;
  }

  void set_format(PixelFormat f) override {
    const std::vector<std::string> offered = offered_formats();
    if (std::find(offered.begin(), offered.end(), to_string(f)) == offered.end()) {
      std::string list;
      for (const auto& o : offered) list += (list.empty() ? "" : ", ") + o;
      throw CameraError(id_ + " offers " + list + "; not " + to_string(f));
    }
    GError* e = nullptr;
    arv_camera_set_pixel_format_from_string(camera_, to_string(f), &e);
    check(e, std::string("setting pixel format ") + to_string(f) + " on " + id_);
    format_ = f;
    restart_stream();
  }

  void set_region(const Region& r) override {
    GError* e = nullptr;
    gint w = r.width, h = r.height;
    if (w <= 0 || h <= 0) {
      arv_camera_get_sensor_size(camera_, &w, &h, &e);
      check(e, "reading the sensor size of " + id_);
    }
    arv_camera_set_region(camera_, r.x, r.y, w, h, &e);
    check(e, "setting the region of " + id_);
    region_ = r;
    restart_stream();
  }

  Frame capture(double timeout) override {
    // A frame lost or damaged in transfer (GigE Vision drops packets under load) is triggered
    // again, until the timeout runs out.
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout);
    ArvBuffer* b = nullptr;
    std::string last = "no frame";
    for (;;) {
      const double left = std::chrono::duration<double>(deadline - std::chrono::steady_clock::now()).count();
      if (left <= 0) throw CameraError(last + " from " + id_ + " within " + std::to_string(timeout) + " s");
      GError* e = nullptr;
      arv_camera_software_trigger(camera_, &e);
      check(e, "triggering " + id_);
      b = arv_stream_timeout_pop_buffer(stream_, static_cast<guint64>(left * 1e6));
      if (!b) throw CameraError("no frame from " + id_ + " within " + std::to_string(timeout) + " s");
      const ArvBufferStatus status = arv_buffer_get_status(b);
      if (status == ARV_BUFFER_STATUS_SUCCESS) break;
      arv_stream_push_buffer(stream_, b);
      last = "only damaged frames (buffer status " + std::to_string(status) + ")";
    }
    Frame f;
    gint x, y, w, h;
    arv_buffer_get_image_region(b, &x, &y, &w, &h);
    std::size_t size = 0;
    const auto* data = static_cast<const std::uint8_t*>(arv_buffer_get_data(b, &size));
    f.width = w;
    f.height = h;
    f.format = format_;
    const std::size_t n = static_cast<std::size_t>(w) * h * channels(format_);
    const std::size_t bytes = bits_per_value(format_) / 8;
    if (size < bytes * n) {
      arv_stream_push_buffer(stream_, b);
      throw CameraError("a short frame from " + id_ + " (" + std::to_string(size) + " bytes for " + std::to_string(w) +
                        " x " + std::to_string(h) + " " + to_string(format_) + ")");
    }
    f.pixels.resize(n);
    if (bytes == 2) {
      std::memcpy(f.pixels.data(), data, 2 * n);  // GenICam's 16-bit formats are little-endian, as is the host
    } else {
      std::copy(data, data + n, f.pixels.begin());
    }
    f.exposure = exposure_;
    f.gain = gain_;
    f.frame_id = arv_buffer_get_frame_id(b);
    f.timestamp = static_cast<double>(arv_buffer_get_timestamp(b)) * 1e-9;
    arv_stream_push_buffer(stream_, b);
    return f;
  }

  void reconnect() override {
    close();
    open();
    if (exposure_ > 0) set_exposure(exposure_);
    set_gain(gain_);
    set_format(format_);
    set_region(region_);
  }

 private:
  void open() {
    GError* e = nullptr;
    // Aravis opens cameras from its device list: refresh it, so that a camera that appeared (or
    // came back) since the last look is found; without it the fake camera never streamed.
    arv_update_device_list();
    camera_ = arv_camera_new(id_.c_str(), &e);
    check(e, "opening camera '" + id_ + "'");
    if (!camera_) throw CameraError("no camera '" + id_ + "'");
    arv_camera_set_trigger(camera_, "Software", &e);
    check(e, "setting software trigger on " + id_);
    // Keep the camera's format where gonio reads it; otherwise the first of these it offers.
    const char* current = arv_camera_get_pixel_format_as_string(camera_, &e);
    check(e, "reading the pixel format of " + id_);
    if (auto f = pixel_format_named(current ? current : "")) {
      format_ = *f;
    } else {
      const std::vector<std::string> offered = offered_formats();
      const char* usable = nullptr;
      for (const char* name : {"Mono16", "Mono8", "BayerRG8", "BayerGR8", "BayerGB8", "BayerBG8", "RGB8"})
        if (!usable && std::find(offered.begin(), offered.end(), name) != offered.end()) usable = name;
      if (!usable)
        throw CameraError(id_ + " offers no pixel format gonio reads (it is in " + (current ? current : "?") + ")");
      arv_camera_set_pixel_format_from_string(camera_, usable, &e);
      check(e, std::string("setting pixel format ") + usable + " on " + id_);
      format_ = *pixel_format_named(usable);
    }
    restart_stream();
  }

  std::vector<std::string> offered_formats() const {
    GError* e = nullptr;
    guint n = 0;
    const char** names = arv_camera_dup_available_pixel_formats_as_strings(camera_, &n, &e);
    check(e, "listing the pixel formats of " + id_);
    std::vector<std::string> out;
    for (guint i = 0; i < n; ++i)
      if (names[i]) out.emplace_back(names[i]);
    g_free(names);
    return out;
  }

  void restart_stream() {
    GError* e = nullptr;
    if (stream_) {
      arv_camera_stop_acquisition(camera_, nullptr);
      g_object_unref(stream_);
      stream_ = nullptr;
    }
    stream_ = arv_camera_create_stream(camera_, nullptr, nullptr, &e);
    check(e, "opening the stream of " + id_);
    const std::size_t payload = arv_camera_get_payload(camera_, &e);
    check(e, "reading the payload size of " + id_);
    for (int i = 0; i < 4; ++i) arv_stream_push_buffer(stream_, arv_buffer_new(payload, nullptr));
    arv_camera_start_acquisition(camera_, &e);
    check(e, "starting acquisition on " + id_);
  }

  void close() {
    if (camera_) arv_camera_stop_acquisition(camera_, nullptr);
    if (stream_) g_object_unref(stream_);
    if (camera_) g_object_unref(camera_);
    stream_ = nullptr;
    camera_ = nullptr;
  }

  std::string id_;
  ArvCamera* camera_ = nullptr;
  ArvStream* stream_ = nullptr;
  double exposure_ = 0, gain_ = 0;
  PixelFormat format_ = PixelFormat::mono16;
  Region region_;
};

}  // namespace

std::unique_ptr<Camera> open_aravis_camera(const std::string& id) {
  return std::make_unique<AravisCamera>(id);
}

}  // namespace gonio::drivers
