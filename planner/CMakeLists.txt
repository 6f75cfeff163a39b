find_package(Ceres 2.1 REQUIRED)
# Debian's libembree-dev: the CPU ray queries of visibility (target `embree`).
find_package(embree 3.13 REQUIRED)

gonio_add_module(NAME planner
  SOURCES
    src/atlas.cpp
    src/brdf.cpp
    src/camera.cpp
    src/cpu_evaluator.cpp
    src/fit.cpp
    src/mesh.cpp
    src/optimise.cpp
    src/ray_visibility.cpp
    src/resample.cpp
    src/sample_file.cpp
    src/scan.cpp
    src/search.cpp
    src/thread_pool.cpp
    src/uncertainty.cpp
    src/visibility.cpp
  PUBLIC Eigen3::Eigen Threads::Threads
  PRIVATE Ceres::ceres embree)
