# Meshes (a reader per format), the object of a scan, atlases and charts, visibility, the
# pinhole camera, the small optimisers.

# CGAL in a library of its own: its compile options (-frounding-math) stay off the numerics.
add_library(gonio_geometry_charts STATIC src/charts.cpp)
target_include_directories(gonio_geometry_charts PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gonio_geometry_charts PRIVATE gonio::base CGAL::CGAL CGAL::Eigen3_support Eigen3::Eigen)
set_target_properties(gonio_geometry_charts PROPERTIES POSITION_INDEPENDENT_CODE ON)
gonio_target_warnings(gonio_geometry_charts)

gonio_add_module(NAME geometry
  SOURCES
    src/atlas.cpp
    src/mesh.cpp
    src/mesh_reading.cpp
    src/object.cpp
    src/read_obj.cpp
    src/read_off.cpp
    src/read_ply.cpp
    src/read_stl.cpp
    src/optimise.cpp
    src/pinhole_camera.cpp
    src/ray_visibility.cpp
    src/visibility.cpp
  PUBLIC gonio::base Eigen3::Eigen Threads::Threads
  PRIVATE embree gonio_geometry_charts)
