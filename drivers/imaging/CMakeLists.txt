# Cameras (Aravis, V4L2), HDR capture and response curves, calibration, colour.
gonio_add_module(NAME imaging
  SOURCES src/aravis_camera.cpp src/calibration.cpp src/colour.cpp src/hdr.cpp src/response.cpp src/v4l2_camera.cpp
  PUBLIC gonio::device Eigen3::Eigen
  PRIVATE PkgConfig::ARAVIS opencv_photo opencv_calib3d opencv_aruco opencv_imgproc opencv_imgcodecs)
