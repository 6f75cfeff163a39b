find_package(nlohmann_json 3.10 REQUIRED)
find_package(PNG REQUIRED)
find_package(OpenEXR REQUIRED)
find_package(spdlog REQUIRED)
find_package(SQLite3 REQUIRED)

# The daemon's library: the rig built from its configuration, capture, planning sessions.
gonio_add_module(NAME daemon
  SOURCES src/daemon_config.cpp src/image_files.cpp src/input.cpp src/journal.cpp src/placement.cpp src/planning.cpp src/rig.cpp src/rig_reachability.cpp src/rig_views.cpp src/radiometry.cpp
          src/reconstruction.cpp src/report_plot.cpp src/scan_engine.cpp src/scan_spec.cpp src/surface_uncertainty.cpp src/uncertainty_png.cpp
  PUBLIC gonio::planner gonio::drivers nlohmann_json::nlohmann_json
  PRIVATE gonio::gpu PNG::PNG OpenEXR::OpenEXR SQLite::SQLite3 tomlplusplus::tomlplusplus opencv_plot opencv_imgproc opencv_imgcodecs)

add_subdirectory(api)

# gonio: the offline command-line tool (planning, replay, the one-pixel object).
add_executable(gonio
  cli/main.cpp
  cli/commands.cpp
  cli/capture_command.cpp
  cli/rig_command.cpp
)
target_link_libraries(gonio PRIVATE gonio::daemon gonio::gpu gonio::sim CLI11::CLI11)
gonio_target_warnings(gonio)
install(TARGETS gonio RUNTIME DESTINATION bin)

# goniod: the scan daemon (the engine is gonio::daemon; --sim links the simulator's devices).
add_executable(goniod goniod/main.cpp)
target_link_libraries(goniod PRIVATE gonio::daemon gonio::api gonio::sim CLI11::CLI11)
target_compile_definitions(goniod PRIVATE GONIO_DEFAULT_SIM_RIG="${PROJECT_SOURCE_DIR}/config/sim.toml")
gonio_target_warnings(goniod)
install(TARGETS goniod RUNTIME DESTINATION bin)


# gonioctl: goniod's command-line client (gonio::api's Client).
add_executable(gonioctl gonioctl/main.cpp)
target_link_libraries(gonioctl PRIVATE gonio::api CLI11::CLI11)
gonio_target_warnings(gonioctl)
install(TARGETS gonioctl RUNTIME DESTINATION bin)
