gonio_add_module(NAME planner
  SOURCES
    src/atlas.cpp
    src/brdf.cpp
    src/cpu_evaluator.cpp
    src/mesh.cpp
    src/optimise.cpp
    src/scan.cpp
    src/search.cpp
    src/thread_pool.cpp
    src/uncertainty.cpp
    src/visibility.cpp
  PUBLIC Eigen3::Eigen Threads::Threads)
