# What every module may use: one logger per module, the strict TOML and JSON readers, the
# configuration error, enums by name.
gonio_add_module(NAME base
  SOURCES src/errors.cpp src/input.cpp src/log.cpp
  PUBLIC Eigen3::Eigen spdlog::spdlog tomlplusplus::tomlplusplus nlohmann_json::nlohmann_json)
