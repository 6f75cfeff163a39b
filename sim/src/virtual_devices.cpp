#include "gonio/sim/virtual_devices.h"

#include <cmath>
#include <utility>

#include "gonio/motion/gantry.h"
#include "gonio/sim/scene.h"
#include "gonio/sim/sim_server.h"
#include "gonio/sim/virtual_camera.h"

namespace gonio::sim {

PoseRenderer::PoseRenderer(const drivers::RigConfig& rig, SimConfig sim) : sim_(std::move(sim)), kinematics_(rig) {}

PoseRenderer::~PoseRenderer() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  changed_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void PoseRenderer::serve() {
  std::unique_lock lock(mutex_);
  for (;;) {
    changed_.wait(lock, [&] { return stop_ || request_; });
    if (!request_) break;
    auto request = std::move(request_);
    request_ = nullptr;
    lock.unlock();
    std::exception_ptr failure;
    try {
      request();
    } catch (...) {
      failure = std::current_exception();
    }
    lock.lock();
    failure_ = failure;
    done_ = true;
    changed_.notify_all();
  }
  scene_.reset();  // on the thread its context is current on
}

const std::vector<float>& PoseRenderer::radiance(const drivers::Joints& joints, double lamp, int width, int height) {
  if (joints == rendered_at_ && lamp == rendered_lamp_ && width == width_ && height == height_) return radiance_;
  std::unique_lock lock(mutex_);
  if (!thread_.joinable()) thread_ = std::thread([this] { serve(); });
  const drivers::RigPose pose = kinematics_.forward(joints);
  request_ = [&, pose] {
    if (!scene_) scene_ = std::make_unique<Scene>(sim_);
    radiance_ = scene_->radiance(pose, lamp, width, height);
  };
  done_ = false;
  changed_.notify_all();
  changed_.wait(lock, [&] { return done_; });
  if (failure_) {
    rendered_lamp_ = -1;  // nothing cached: the next call renders again
    std::rethrow_exception(std::exchange(failure_, nullptr));
  }
  rendered_at_ = joints;
  rendered_lamp_ = lamp;
  width_ = width;
  height_ = height;
  return radiance_;
}

namespace {

// The virtual sensor looking at the rig's scene from the gantry's present pose.
class RigCamera final : public drivers::Camera {
 public:
  RigCamera(const rig::DeviceContext& d, const SimConfig& sim, std::shared_ptr<const SimServer> server)
      : gantry_(d.gantry),
        light_(d.light),
        server_(std::move(server)),
        camera_fov_(sim.camera_fov),
        renderer_(d.rig, sim),
        sensor_(sensor_model(d.rig), [this](int w, int h) {
          const double lamp = light_ ? (light_->state() == drivers::LightState::on ? light_->intensity() : 0.0) : 1.0;
          return renderer_.radiance(gantry_.position(), lamp, w, h);
        }) {}
  RigCamera(const RigCamera&) = delete;
  RigCamera& operator=(const RigCamera&) = delete;

  std::string id() const override { return "virtual"; }
  void set_exposure(double seconds) override {
    sensor_.set_exposure(seconds);
    exposure_ = seconds;
  }
  void set_gain(double db) override { sensor_.set_gain(db); }
  void set_format(drivers::PixelFormat f) override {
    sensor_.set_format(f);
    format_ = f;
  }
  void set_region(const drivers::Region& r) override { sensor_.set_region(r); }
  drivers::Frame capture(double timeout) override {
    if (server_ && server_->camera_failed())
      throw drivers::CameraError("the virtual camera delivered no frame within " + std::to_string(timeout) + " s");
    return sensor_.capture(timeout);
  }
  void reconnect() override {}
  // Exact: the renderer's pinhole for the configured field of view, and the sensor's gain.
  std::optional<drivers::CameraCalibration> calibration() const override {
    drivers::CameraCalibration c;
    const SensorModel& s = sensor_.sensor();
    c.width = s.width;
    c.height = s.height;
    c.fx = c.fy = 0.5 * s.width / std::tan(0.5 * camera_fov_);
    c.cx = 0.5 * s.width;
    c.cy = 0.5 * s.height;
    // Merged HDR values are counts per second above black: expected_counts is linear in radiance.
    c.counts_per_radiance = (sensor_.expected_counts(1.0) - sensor_.expected_counts(0.0)) / exposure_;
    if (drivers::bits_per_value(format_) == 8) c.counts_per_radiance *= 255.0 / (std::pow(2.0, s.bits) - 1);
    // A colour format's channels each behind its filter (a monochrome one sees them unfiltered).
    if (drivers::is_bayer(format_) || drivers::channels(format_) == 3) c.channel_balance = s.colour_filters;
    return c;
  }

 private:
  static SensorModel sensor_model(const drivers::RigConfig& rig) {
    SensorModel s;
    s.width = rig.camera.width;
    s.height = rig.camera.height;
    return s;
  }
  drivers::Gantry& gantry_;
  drivers::Light* light_;
  std::shared_ptr<const SimServer> server_;  // held, so that it outlives every camera asking it
  double camera_fov_;
  PoseRenderer renderer_;
  VirtualCamera sensor_;
  double exposure_ = 0.01;
  drivers::PixelFormat format_ = drivers::PixelFormat::mono16;
};

// A lamp on the light arm, in process: it does what it is told.
class VirtualLight final : public drivers::Light {
 public:
  void on() override { state_ = drivers::LightState::on; }
  void off() override { state_ = drivers::LightState::off; }
  void set_intensity(double f) override {
    if (!(f >= 0.0 && f <= 1.0)) throw drivers::LightError("the intensity must lie in [0, 1]");
    intensity_ = f;
  }
  drivers::LightState state() const override { return state_; }
  double intensity() const override { return intensity_; }

 private:
  drivers::LightState state_ = drivers::LightState::off;
  double intensity_ = 1.0;
};

}  // namespace

void add_virtual_devices(rig::DeviceRegistry& devices, const SimConfig& sim, std::shared_ptr<const SimServer> server) {
  devices.add_camera(
      "virtual", [sim, server](const rig::DeviceContext& d) { return std::make_unique<RigCamera>(d, sim, server); });
  devices.add_light("virtual", [](const rig::DeviceContext&) { return std::make_unique<VirtualLight>(); });
}

}  // namespace gonio::sim
