find_package(GTest REQUIRED)
include(GoogleTest)

gonio_add_test(NAME base_tests
  SOURCES base/base_test.cpp
  LIBS gonio::base
  LABELS base)

gonio_add_test(NAME geometry_tests
  SOURCES geometry/atlas_test.cpp geometry/mesh_corpus_test.cpp geometry/mesh_test.cpp geometry/visibility_test.cpp
  LIBS gonio::planner
  LABELS geometry)
target_compile_definitions(geometry_tests PRIVATE GONIO_FUZZ_CORPUS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus")

gonio_add_test(NAME planner_tests
  SOURCES planner/brdf_test.cpp planner/evaluator_test.cpp planner/planner_test.cpp planner/uncertainty_test.cpp
  LIBS gonio::planner
  LABELS planner)

gonio_add_test(NAME fit_tests
  SOURCES fit/fit_test.cpp fit/placement_test.cpp fit/resample_test.cpp
  LIBS gonio::fit
  LABELS fit)

# Benchmarks: built with the tests, run by hand (see README), in build/tests/bench/.
find_package(benchmark REQUIRED)
function(gonio_add_benchmark name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ${ARGN} benchmark::benchmark)
  target_compile_definitions(${name} PRIVATE GONIO_TEST_DATA_DIR="${GONIO_DATA_DIR}")
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/bench)
  gonio_target_warnings(${name})
  add_dependencies(${name} gonio_data)
endfunction()
gonio_add_benchmark(planner_bench bench/planner_bench.cpp gonio::planner)
gonio_add_benchmark(mesh_bench bench/mesh_bench.cpp gonio::planner)
gonio_add_benchmark(gpu_bench bench/gpu_bench.cpp gonio::gpu)
gonio_add_benchmark(motion_bench bench/motion_bench.cpp gonio::sim)
target_compile_definitions(motion_bench PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gonio_add_benchmark(capture_bench bench/capture_bench.cpp gonio::sim)
gonio_add_benchmark(scan_bench bench/scan_bench.cpp gonio::daemon gonio::sim)
target_compile_definitions(scan_bench PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gonio_add_benchmark(scan_time_bench bench/scan_time_bench.cpp gonio::daemon)
target_compile_definitions(scan_time_bench PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gonio_add_benchmark(fit_bench bench/fit_bench.cpp gonio::daemon gonio::sim)
target_compile_definitions(fit_bench PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

gonio_add_benchmark(api_bench bench/api_bench.cpp gonio::api gonio::sim)
target_compile_definitions(api_bench PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

gonio_add_test(NAME cli_tests
  SOURCES cli/gonio_cli_test.cpp
  LIBS nlohmann_json::nlohmann_json
  LABELS cli)
target_compile_definitions(cli_tests PRIVATE GONIO_BINARY="$<TARGET_FILE:gonio>")
add_dependencies(cli_tests gonio)

gonio_add_test(NAME gpu_tests
  SOURCES gpu/gpu_evaluator_test.cpp gpu/renderer_test.cpp
  LIBS gonio::gpu
  LABELS gpu)

gonio_add_test(NAME device_tests
  SOURCES device/rig_config_test.cpp
  LIBS gonio::device
  LABELS device)
target_compile_definitions(device_tests PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

gonio_add_test(NAME motion_tests
  SOURCES motion/motion_test.cpp
  LIBS gonio::sim
  LABELS motion)
target_compile_definitions(motion_tests PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

gonio_add_test(NAME sim_process_tests
  SOURCES sim/sim_process_test.cpp
  LIBS gonio::rig nlohmann_json::nlohmann_json
  LABELS motion
  LOCK gige)
target_compile_definitions(sim_process_tests PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                      GONIO_SIM_BINARY="$<TARGET_FILE:gonio-sim>"
                                                      GONIO_BINARY="$<TARGET_FILE:gonio>")
add_dependencies(sim_process_tests gonio-sim gonio)

# gonio-sim's Modbus server against raw sockets and libmodbus clients: floods, slow clients,
# every function code that writes.
gonio_add_test(NAME sim_server_tests
  SOURCES sim/sim_server_test.cpp
  LIBS gonio::sim PkgConfig::MODBUS
  LABELS motion)
target_compile_definitions(sim_server_tests PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

gonio_add_test(NAME rtu_tests
  SOURCES motion/rtu_test.cpp
  LIBS gonio::motion PkgConfig::MODBUS
  LABELS motion)

# The virtual GigE camera listens on loopback's GVCP port: one at a time.
gonio_add_test(NAME camera_tests
  SOURCES imaging/camera_test.cpp
  LIBS gonio::sim
  LABELS imaging
  LOCK gige)

gonio_add_test(NAME calibration_tests
  SOURCES imaging/calibration_test.cpp
  LIBS gonio::imaging opencv_aruco opencv_calib3d opencv_imgproc
  LABELS imaging)

gonio_add_test(NAME hdr_tests
  SOURCES imaging/hdr_test.cpp imaging/colour_test.cpp
  LIBS gonio::imaging
  LABELS imaging)

gonio_add_test(NAME virtual_camera_tests
  SOURCES sim/virtual_camera_test.cpp
  LIBS gonio::sim gonio::gpu
  LABELS imaging
  LOCK gige)

gonio_add_test(NAME simulated_camera_tests
  SOURCES sim/simulated_camera_test.cpp
  LIBS gonio::sim gonio::gpu
  LABELS imaging
  LOCK gige)
target_compile_definitions(simulated_camera_tests PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

gonio_add_test(NAME light_tests
  SOURCES light/light_test.cpp
  LIBS gonio::light gonio::motion
  LABELS imaging)

# Under umockdev-run, which presents the USB lamp of usb_lamp.umockdev to libusb and answers its
# transfers from usb_lamp.ioctl. A transfer that would wait forever is cut off by TIMEOUT.
find_program(UMOCKDEV_RUN umockdev-run REQUIRED)
add_executable(usb_umockdev_tests light/usb_umockdev_test.cpp)
target_link_libraries(usb_umockdev_tests PRIVATE gonio::light GTest::gtest_main)
gonio_target_warnings(usb_umockdev_tests)
add_test(NAME UsbLight.UnderUmockdev
         COMMAND ${UMOCKDEV_RUN} -d ${CMAKE_CURRENT_SOURCE_DIR}/light/usb_lamp.umockdev
                 -i /dev/bus/usb/001/002=${CMAKE_CURRENT_SOURCE_DIR}/light/usb_lamp.ioctl
                 -- $<TARGET_FILE:usb_umockdev_tests>)
set_tests_properties(UsbLight.UnderUmockdev PROPERTIES LABELS imaging TIMEOUT 60)
if(GONIO_SANITIZE AND NOT GONIO_SANITIZE STREQUAL "thread")
  # umockdev-run preloads its library ahead of ASan's runtime, which ASan would refuse.
  set_tests_properties(UsbLight.UnderUmockdev PROPERTIES ENVIRONMENT ASAN_OPTIONS=verify_asan_link_order=0)
endif()

gonio_add_test(NAME v4l2_tests
  SOURCES imaging/v4l2_test.cpp
  LIBS gonio::imaging
  LABELS imaging)

gonio_add_test(NAME materials_tests
  SOURCES sim/materials_test.cpp sim/reflectance_test.cpp
  LIBS gonio::sim gonio::gpu
  LABELS imaging)

gonio_add_test(NAME rig_tests
  SOURCES rig/calibration_file_test.cpp rig/device_registry_test.cpp rig/rig_reachability_test.cpp
  LIBS gonio::rig
  LABELS rig)
target_compile_definitions(rig_tests PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

gonio_add_test(NAME daemon_tests
  SOURCES daemon/config_test.cpp
  LIBS gonio::daemon
  LABELS daemon)
target_compile_definitions(daemon_tests PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The scan engine against the simulated gantry in process (it reads the views' EXR and PNG files).
gonio_add_test(NAME scan_engine_tests
  SOURCES daemon/scan_engine_test.cpp
  LIBS gonio::daemon gonio::sim gonio::gpu OpenEXR::OpenEXR PNG::PNG
  LABELS daemon)
target_compile_definitions(scan_engine_tests PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The fit of a simulated scan against the scene's ground truth.
gonio_add_test(NAME fit_scan_tests
  SOURCES fit/fit_scan_test.cpp fit/reconstruction_test.cpp
  LIBS gonio::daemon gonio::sim gonio::gpu nlohmann_json::nlohmann_json opencv_imgcodecs opencv_imgproc
  LABELS daemon)
target_compile_definitions(fit_scan_tests PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# goniod as a process, killed and restarted (its journal read with SQLite directly). The soak:
# tests/soak/crash-soak.sh.
gonio_add_test(NAME goniod_tests
  SOURCES daemon/goniod_crash_test.cpp
  LIBS gonio::daemon SQLite::SQLite3
  LABELS daemon)
target_compile_definitions(goniod_tests PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                 GONIOD_BINARY="$<TARGET_FILE:goniod>")
add_dependencies(goniod_tests goniod)

# The fuzz targets' corpora (tests/fuzz/corpus/<target>), replayed: every input accepted or
# refused as its reader promises (the mesh corpus: planner_tests).
gonio_add_test(NAME corpus_tests
  SOURCES fuzz/corpus_test.cpp
  LIBS gonio::daemon gonio::sim
  LABELS fuzz)
target_compile_definitions(corpus_tests PRIVATE GONIO_FUZZ_CORPUS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus"
                                                 GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# goniod's API over real HTTP (loopback TCP, a Unix socket) against the engine on the simulated
# rig; the hostile-request loop (GONIO_API_HOSTILE_REQUESTS, README) and the OpenAPI document.
# The dashboard's test drives Debian's chromium with npm's puppeteer-core (.ci/install-deps
# installs both); without chromium it skips, saying so.
find_program(GONIO_CHROMIUM NAMES chromium chromium-browser)
find_program(GONIO_NODE node)
set(GONIO_NODE_PATH "")
find_program(GONIO_NPM npm)
if(GONIO_NPM)
  execute_process(COMMAND ${GONIO_NPM} root -g OUTPUT_VARIABLE GONIO_NODE_PATH OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
endif()
gonio_add_test(NAME api_tests
  SOURCES api/api_test.cpp api/connections_test.cpp api/hostile_test.cpp api/openapi_test.cpp api/gonioctl_test.cpp api/notify_test.cpp
          api/upload_test.cpp api/dashboard_test.cpp api/access_test.cpp api/tls_test.cpp
  LIBS gonio::api gonio::sim gonio::gpu PNG::PNG
  LABELS api)
target_compile_definitions(api_tests PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                             GONIOD_BINARY="$<TARGET_FILE:goniod>"
                                             GONIOCTL_BINARY="$<TARGET_FILE:gonioctl>"
                                             GONIO_CHROMIUM="${GONIO_CHROMIUM}"
                                             GONIO_NODE="${GONIO_NODE}"
                                             GONIO_NODE_PATH="${GONIO_NODE_PATH}")
add_dependencies(api_tests goniod gonioctl)
# The TLS tests make their CA and certificates at run time (nothing committed) with openssl.
find_program(GONIO_OPENSSL openssl REQUIRED)
target_compile_definitions(api_tests PRIVATE GONIO_OPENSSL="${GONIO_OPENSSL}")

# The Python client (daemon/api/python) against goniod --sim as a process, with Debian's
# python3 and pytest (.ci/install-deps); numpy and matplotlib for the frames as arrays.
find_program(GONIO_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT GONIO_PYTHON)
  find_program(GONIO_PYTHON python3 REQUIRED)
endif()
add_test(NAME PythonClient.Pytest
         COMMAND ${GONIO_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python/test_client.py)
# Refits as Slurm array tasks: munged, slurmctld and slurmd started by the test on loopback
# (Debian's slurm-wlm and munge); skipped, saying why, where they cannot start.
add_test(NAME Batch.SlurmArrayRefitsScans
         COMMAND ${GONIO_PYTHON} -m pytest -q -rs -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python/test_slurm.py)
set_tests_properties(Batch.SlurmArrayRefitsScans PROPERTIES
  LABELS batch RUN_SERIAL ON
  SKIP_REGULAR_EXPRESSION "SKIPPED"
  ENVIRONMENT "PYTHONDONTWRITEBYTECODE=1;GONIO_SOURCE_DIR=${PROJECT_SOURCE_DIR};GONIOD_BINARY=$<TARGET_FILE:goniod>;GONIO_BINARY=$<TARGET_FILE:gonio>;GONIO_OPENSSL=${GONIO_OPENSSL}")
add_test(NAME PythonClient.ExampleRuns
         COMMAND ${GONIO_PYTHON} ${PROJECT_SOURCE_DIR}/daemon/api/python/examples/scan_and_plot.py
                 --goniod $<TARGET_FILE:goniod> --views 4 --out ${CMAKE_CURRENT_BINARY_DIR}/python-example)
set_tests_properties(PythonClient.ExampleRuns PROPERTIES LABELS api ENVIRONMENT "PYTHONDONTWRITEBYTECODE=1"
  PASS_REGULAR_EXPRESSION "completed\nwrote .*rank-over-views.png and .*diffuse.png")
set_tests_properties(PythonClient.Pytest PROPERTIES
  LABELS api
  ENVIRONMENT "PYTHONDONTWRITEBYTECODE=1;GONIO_SOURCE_DIR=${PROJECT_SOURCE_DIR};GONIOD_BINARY=$<TARGET_FILE:goniod>;GONIO_OPENSSL=${GONIO_OPENSSL}")
# The OpenAPI document against the OpenAPI 3.1 schema: npm's @seriousme/openapi-schema-validator,
# which .ci/install-deps installs. Missing, the test fails saying so rather than passing unseen.
find_program(GONIO_VALIDATE_API validate-api)
if(GONIO_VALIDATE_API)
  add_test(NAME ApiOpenApi.ValidatesAgainstTheSchema
           COMMAND ${GONIO_VALIDATE_API} ${PROJECT_SOURCE_DIR}/daemon/api/openapi.json)
else()
  add_test(NAME ApiOpenApi.ValidatesAgainstTheSchema
           COMMAND ${CMAKE_COMMAND} -E echo "no validate-api: run .ci/install-deps (npm @seriousme/openapi-schema-validator)")
  set_tests_properties(ApiOpenApi.ValidatesAgainstTheSchema PROPERTIES WILL_FAIL ON)
endif()
set_tests_properties(ApiOpenApi.ValidatesAgainstTheSchema PROPERTIES LABELS api)

# goniod's unit file, as installed but naming the built goniod.
find_program(GONIO_SYSTEMD_ANALYZE systemd-analyze REQUIRED)
add_test(NAME Systemd.UnitVerifies
         COMMAND ${GONIO_SYSTEMD_ANALYZE} verify ${PROJECT_BINARY_DIR}/systemd/verify/goniod.service)
# The unit as installed, rated by systemd's own exposure score: at most 2.5 (25 on the threshold's scale).
add_test(NAME Systemd.UnitExposureAtMost2.5
         COMMAND ${GONIO_SYSTEMD_ANALYZE} security --offline=yes --threshold=25 --no-pager
                 ${PROJECT_BINARY_DIR}/systemd/goniod.service)
set_tests_properties(Systemd.UnitVerifies Systemd.UnitExposureAtMost2.5 PROPERTIES LABELS api)

if(GONIO_FUZZ)
  function(gonio_add_fuzz name)
    add_executable(${name} fuzz/${name}.cpp)
    target_link_libraries(${name} PRIVATE ${ARGN})
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
    target_compile_definitions(${name} PRIVATE GONIO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  endfunction()
  gonio_add_fuzz(mesh_fuzz gonio::geometry)
  gonio_add_fuzz(rig_config_fuzz gonio::sim)
  gonio_add_fuzz(daemon_config_fuzz gonio::daemon)
  gonio_add_fuzz(views_fuzz gonio::daemon)
  gonio_add_fuzz(sim_modbus_fuzz gonio::sim)
endif()
