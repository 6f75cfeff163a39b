# The computation, in the order its modules use each other: base (logging, the strict readers,
# the errors), geometry, the planner, the fit. Nothing here knows of motors, cameras or HTTP.
add_subdirectory(base)
add_subdirectory(geometry)
add_subdirectory(planner)
add_subdirectory(fit)
