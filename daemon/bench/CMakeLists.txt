# gonio bench: simulated scans of materials the fit does not assume, fitted and re-rendered at
# held-out views against the truth and the model's floor.
gonio_add_module(NAME bench
  SOURCES src/bench.cpp src/bench_plot.cpp
  PUBLIC gonio::planner gonio::geometry
  PRIVATE gonio::daemon gonio::sim gonio::gpu gonio::fit opencv_imgproc opencv_imgcodecs nlohmann_json::nlohmann_json)
