# From frames to an SVBRDF: resampling into the atlas, the sample file, the clustered Lafortune
# fit (Ceres), placement and radiometry estimates, and the image files the results are written as.
gonio_add_module(NAME fit
  SOURCES
    src/fit.cpp
    src/image_files.cpp
    src/placement.cpp
    src/radiometry.cpp
    src/report_plot.cpp
    src/resample.cpp
    src/results.cpp
    src/sample_file.cpp
    src/uncertainty_png.cpp
  PUBLIC gonio::planner
  PRIVATE Ceres::ceres PNG::PNG OpenEXR::OpenEXR opencv_plot opencv_imgproc opencv_imgcodecs)
