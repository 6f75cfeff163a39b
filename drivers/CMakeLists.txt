find_package(spdlog REQUIRED)
# Motion (Modbus axes, kinematics, safety, the rig's configuration), cameras, HDR, lights.
gonio_add_module(NAME drivers
  SOURCES
    src/aravis_camera.cpp
    src/calibration.cpp
    src/colour.cpp
    src/device_error.cpp
    src/devices.cpp
    src/gantry.cpp
    src/hdr.cpp
    src/kinematics.cpp
    src/light.cpp
    src/log.cpp
    src/modbus_axis.cpp
    src/modbus_light.cpp
    src/modbus_link.cpp
    src/pixel_format.cpp
    src/register_profile.cpp
    src/response.cpp
    src/rig_config.cpp
    src/safety.cpp
    src/v4l2_camera.cpp
  PUBLIC Eigen3::Eigen spdlog::spdlog
  PRIVATE PkgConfig::MODBUS PkgConfig::ARAVIS PkgConfig::USB tomlplusplus::tomlplusplus opencv_photo opencv_calib3d opencv_aruco opencv_imgproc opencv_imgcodecs)
