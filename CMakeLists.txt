cmake_minimum_required(VERSION 3.25)
project(gonio VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  # The planner's numbers (and its benchmarks) only mean something optimised.
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GONIO_WERROR "Treat compiler warnings as errors" OFF)
option(GONIO_BUILD_TESTS "Build the tests and benchmarks" ON)
# Fuzz targets (tests/fuzz/): clang's libFuzzer with AddressSanitizer and UBSan over the code
# they reach. A build of its own (docs/tool.md, "Fuzzing"); not for the test suite.
option(GONIO_FUZZ "Build the fuzz targets (clang)" OFF)
if(GONIO_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "GONIO_FUZZ needs clang (libFuzzer): CC=clang CXX=clang++ cmake -DGONIO_FUZZ=ON ...")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# Sanitizers over every target, tests included (docs/tool.md, "Sanitizers"), each a build of its
# own, with the compiler the build uses (gcc or clang): ON or address for AddressSanitizer and
# UBSan, thread for ThreadSanitizer (tests/tsan.supp names the uninstrumented libraries' own races).
set(GONIO_SANITIZE OFF CACHE STRING "OFF; ON or address: ASan + UBSan; thread: TSan")
set_property(CACHE GONIO_SANITIZE PROPERTY STRINGS OFF ON address thread)
if(GONIO_SANITIZE AND GONIO_FUZZ)
  message(FATAL_ERROR "GONIO_FUZZ already builds with the sanitizers: leave GONIO_SANITIZE off")
endif()
if(GONIO_SANITIZE STREQUAL "thread")
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
elseif(GONIO_SANITIZE STREQUAL "address" OR GONIO_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

include(cmake/GonioHelpers.cmake)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(MODBUS REQUIRED IMPORTED_TARGET libmodbus)
pkg_check_modules(ARAVIS REQUIRED IMPORTED_TARGET aravis-0.8)
pkg_check_modules(USB REQUIRED IMPORTED_TARGET libusb-1.0)
find_package(tomlplusplus REQUIRED)
find_package(OpenCV 4.6 REQUIRED COMPONENTS core photo calib3d aruco plot imgproc imgcodecs)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(Ceres 2.1 REQUIRED)
find_package(embree 3.13 REQUIRED)  # Debian's libembree-dev: the CPU ray queries of visibility
find_package(CGAL 5.5 REQUIRED)     # chart atlases (surface mesh parameterisation)
include(CGAL_Eigen3_support)
find_package(PNG REQUIRED)
find_package(OpenEXR REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(OpenGL REQUIRED COMPONENTS OpenGL EGL)
find_package(glm REQUIRED)  # the GL matrices (Debian's libglm-dev)

# Bundled real mesh: the duck of Debian's assimp-testmodels (with UVs), converted to OBJ.
find_program(GONIO_ASSIMP assimp)
find_file(GONIO_DUCK_DAE duck_triangulate.dae PATHS /usr/share/assimp/models/Collada NO_DEFAULT_PATH)
if(NOT GONIO_ASSIMP OR NOT GONIO_DUCK_DAE)
  message(FATAL_ERROR "gonio needs Debian's assimp-utils and assimp-testmodels for its bundled "
                      "duck mesh: run .ci/install-deps")
endif()
set(GONIO_DATA_DIR ${PROJECT_BINARY_DIR}/data)
add_custom_command(
  OUTPUT ${GONIO_DATA_DIR}/duck.obj
  COMMAND ${CMAKE_COMMAND} -E make_directory ${GONIO_DATA_DIR}
  COMMAND ${GONIO_ASSIMP} export ${GONIO_DUCK_DAE} ${GONIO_DATA_DIR}/duck.obj > /dev/null
  DEPENDS ${GONIO_DUCK_DAE}
  COMMENT "Converting the bundled duck mesh to OBJ")
add_custom_target(gonio_data ALL DEPENDS ${GONIO_DATA_DIR}/duck.obj)

add_subdirectory(planner)
add_subdirectory(drivers)
add_subdirectory(gpu)
add_subdirectory(sim)
add_subdirectory(daemon)
add_subdirectory(systemd)

if(GONIO_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
