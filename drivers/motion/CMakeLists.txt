# The gantry's axes over Modbus (TCP or RTU): the link, the axes, kinematics, soft limits.
gonio_add_module(NAME motion
  SOURCES src/gantry.cpp src/kinematics.cpp src/modbus_axis.cpp src/modbus_link.cpp src/safety.cpp
  PUBLIC gonio::device Eigen3::Eigen
  PRIVATE PkgConfig::MODBUS)
