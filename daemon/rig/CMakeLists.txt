# The rig from its configuration: its devices opened through a driver registry, reachability,
# the views around an object, and the calibration procedures that move it.
gonio_add_module(NAME rig
  SOURCES src/device_registry.cpp src/placement_calibration.cpp src/radiometry_calibration.cpp src/rig.cpp
          src/rig_reachability.cpp src/rig_views.cpp
  PUBLIC gonio::motion gonio::imaging gonio::light gonio::fit nlohmann_json::nlohmann_json)
