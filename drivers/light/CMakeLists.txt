# Lights: a lamp controller over USB (libusb), a relay or dimmer on the gantry's Modbus bus, fixed.
gonio_add_module(NAME light
  SOURCES src/light.cpp src/modbus_light.cpp
  PUBLIC gonio::device
  PRIVATE gonio::motion PkgConfig::USB)
