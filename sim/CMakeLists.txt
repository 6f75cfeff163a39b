# The simulated gantry (a Modbus TCP server speaking each axis's register profile, and a lamp),
# the virtual camera (in process, and at the gantry's pose over GigE Vision) and the
# ground-truth materials.
gonio_add_module(NAME sim
  SOURCES src/virtual_devices.cpp src/in_process.cpp src/materials.cpp src/material_config.cpp src/merl.cpp src/reflectance.cpp src/scene.cpp src/sim_config.cpp src/sim_server.cpp src/simulated_camera.cpp src/virtual_camera.cpp
          src/virtual_gige_camera.cpp
  PUBLIC gonio::rig gonio::planner
  PRIVATE gonio::gpu PkgConfig::ARAVIS tomlplusplus::tomlplusplus)

add_executable(gonio-sim src/gonio_sim_main.cpp)
target_link_libraries(gonio-sim PRIVATE gonio::sim CLI11::CLI11)
gonio_target_warnings(gonio-sim)
