// Capture latency from the virtual camera at 1024 x 1024 Mono16, in process and over GigE
// Vision on loopback through the Aravis driver:
//   build/tests/bench/capture_bench
// One capture per iteration (trigger, wait, copy): the time per iteration is the latency, its
// inverse the throughput.

#include <benchmark/benchmark.h>

#include <unistd.h>

#include "gonio/imaging/camera.h"
#include "gonio/sim/virtual_camera.h"
#include "gonio/sim/virtual_gige_camera.h"

namespace {

gonio::sim::SensorModel sensor() {
  gonio::sim::SensorModel s;
  s.width = s.height = 1024;
  return s;
}

gonio::sim::RadianceSource gradient() {
  return [](int w, int h) {
    std::vector<float> L(static_cast<std::size_t>(w) * h);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) L[static_cast<std::size_t>(y) * w + x] = 0.01f * (x + y) / 20.48f;
    return L;
  };
}

void BM_InProcess(benchmark::State& state) {
  gonio::sim::VirtualCamera cam(sensor(), gradient());
  cam.set_exposure(0.01);
  for (auto _ : state) benchmark::DoNotOptimize(cam.capture(1.0));
  state.SetBytesProcessed(state.iterations() * 1024 * 1024 * 2);
}
BENCHMARK(BM_InProcess)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_GigEVision(benchmark::State& state) {
  gonio::sim::VirtualCamera sensor_model(sensor(), gradient());
  gonio::sim::VirtualGigECamera gige(
      "GONIOB" + std::to_string(getpid()),
      [&](int, int, double exposure, double, gonio::drivers::PixelFormat format, std::uint16_t* out) {
        sensor_model.set_format(format);
        sensor_model.set_exposure(exposure);
        const auto f = sensor_model.capture(1.0);
        std::copy(f.pixels.begin(), f.pixels.end(), out);
      });
  auto cam = gonio::drivers::open_aravis_camera(gige.aravis_id());
  cam->set_region({0, 0, 1024, 1024});
  cam->set_format(gonio::drivers::PixelFormat::mono16);
  cam->set_exposure(0.01);
  for (auto _ : state) benchmark::DoNotOptimize(cam->capture(5.0));
  state.SetBytesProcessed(state.iterations() * 1024 * 1024 * 2);
}
BENCHMARK(BM_GigEVision)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);

}  // namespace

BENCHMARK_MAIN();
