# What every driver is made of: the rig file's device configuration (read strictly), the device
# error, pixel formats and register profiles.
gonio_add_module(NAME device
  SOURCES src/device_error.cpp src/pixel_format.cpp src/register_profile.cpp src/rig_config.cpp
  PUBLIC gonio::base)
