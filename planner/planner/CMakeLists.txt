# The method of Lensch et al. 2003: BRDF models, the per-point uncertainty, the objective, the
# CPU evaluator, the view search and its baselines.
gonio_add_module(NAME planner
  SOURCES
    src/brdf.cpp
    src/cpu_evaluator.cpp
    src/plan.cpp
    src/search.cpp
    src/thread_pool.cpp
    src/uncertainty.cpp
  PUBLIC gonio::geometry Eigen3::Eigen Threads::Threads)
