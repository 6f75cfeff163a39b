# The daemon's library: the scan engine (threads, queues, lifecycle), the journal, scan specs,
# goniod's configuration, planning sessions and each scan's reconstruction.
gonio_add_module(NAME daemon
  SOURCES src/daemon_config.cpp src/journal.cpp src/planning_session.cpp src/reconstruction.cpp src/scan_engine.cpp
          src/scan_spec.cpp src/surface_uncertainty.cpp
  PUBLIC gonio::rig gonio::planner nlohmann_json::nlohmann_json
  PRIVATE gonio::gpu SQLite::SQLite3)
