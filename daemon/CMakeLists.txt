# The rig, the daemon's library, the API, and the executables over them.
add_subdirectory(rig)
add_subdirectory(daemon)
add_subdirectory(api)
add_subdirectory(bench)

# gonio: the offline command-line tool (planning, replay, the one-pixel object).
add_executable(gonio
  cli/main.cpp
  cli/commands.cpp
  cli/capture_command.cpp
  cli/rig_command.cpp
  cli/bench_command.cpp
)
target_link_libraries(gonio PRIVATE gonio::daemon gonio::gpu gonio::sim gonio::bench CLI11::CLI11)
target_compile_definitions(gonio PRIVATE GONIO_DEFAULT_SIM_RIG="${PROJECT_SOURCE_DIR}/config/sim.toml")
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
