find_package(Ceres 2.1 REQUIRED)
# Debian's libembree-dev: the CPU ray queries of visibility (target `embree`).
find_package(embree 3.13 REQUIRED)
find_package(CGAL 5.5 REQUIRED)  # chart atlases (surface mesh parameterisation); Debian's libcgal-dev
include(CGAL_Eigen3_support)

# CGAL in a library of its own: its compile options (-frounding-math) stay off the planner's numerics.
add_library(gonio_planner_charts STATIC src/charts.cpp)
target_include_directories(gonio_planner_charts PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gonio_planner_charts PRIVATE CGAL::CGAL CGAL::Eigen3_support Eigen3::Eigen)
set_target_properties(gonio_planner_charts PROPERTIES POSITION_INDEPENDENT_CODE ON)
gonio_target_warnings(gonio_planner_charts)

gonio_add_module(NAME planner
  SOURCES
    src/atlas.cpp
    src/brdf.cpp
    src/camera.cpp
    src/cpu_evaluator.cpp
    src/fit.cpp
    src/mesh.cpp
    src/optimise.cpp
    src/placement.cpp
    src/ray_visibility.cpp
    src/resample.cpp
    src/sample_file.cpp
    src/scan.cpp
    src/search.cpp
    src/thread_pool.cpp
    src/uncertainty.cpp
    src/visibility.cpp
  PUBLIC Eigen3::Eigen Threads::Threads
  PRIVATE Ceres::ceres embree gonio_planner_charts)
