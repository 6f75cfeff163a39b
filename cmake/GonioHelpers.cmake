# Compiler warnings shared by every gonio target.
function(gonio_target_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic)
  if(GONIO_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# gonio_add_test(NAME name SOURCES a.cpp ... LIBS lib ... [LABELS l ...] [LOCK resource])
# One GoogleTest executable, registered test by test with ctest so they run in parallel; tests
# sharing a LOCK (a fixed port, say) never run at the same time.
function(gonio_add_test)
  cmake_parse_arguments(T "" "NAME;LOCK" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${T_NAME} ${T_SOURCES})
  target_link_libraries(${T_NAME} PRIVATE ${T_LIBS} GTest::gtest_main)
  target_compile_definitions(${T_NAME} PRIVATE
    GONIO_TEST_DATA_DIR="${GONIO_DATA_DIR}")
  add_dependencies(${T_NAME} gonio_data)
  gonio_target_warnings(${T_NAME})
  set(lock)
  if(T_LOCK)
    set(lock RESOURCE_LOCK ${T_LOCK})
  endif()
  set(environment)
  if(GONIO_SANITIZE STREQUAL "thread")
    set(environment ENVIRONMENT "TSAN_OPTIONS=suppressions=${PROJECT_SOURCE_DIR}/tests/tsan.supp halt_on_error=1 second_deadlock_stack=1")
  endif()
  gtest_discover_tests(${T_NAME} PROPERTIES LABELS "${T_LABELS}" ${lock} ${environment} DISCOVERY_TIMEOUT 60)
endfunction()

# gonio_add_module(NAME module SOURCES a.cpp ... [PUBLIC lib ...] [PRIVATE lib ...])
# One library per module: target gonio_<module>, alias gonio::<module>, public headers under
# <module>/include/gonio/<module>/.
function(gonio_add_module)
  cmake_parse_arguments(M "" "NAME" "SOURCES;PUBLIC;PRIVATE" ${ARGN})
  add_library(gonio_${M_NAME} ${M_SOURCES})
  add_library(gonio::${M_NAME} ALIAS gonio_${M_NAME})
  target_include_directories(gonio_${M_NAME} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(gonio_${M_NAME} PUBLIC ${M_PUBLIC} PRIVATE ${M_PRIVATE})
  gonio_target_warnings(gonio_${M_NAME})
endfunction()

# gonio_embed_files(HEADER out.h NAMESPACE ns FILES a.ext ... COMMENT text)
# Writes HEADER with each file as `inline constexpr char kNameExt[]` in namespace ns
# (cmake/embed_files.cmake), again whenever one of them changes.
function(gonio_embed_files)
  cmake_parse_arguments(E "" "HEADER;NAMESPACE;COMMENT" "FILES" ${ARGN})
  string(REPLACE ";" "|" files "${E_FILES}")
  add_custom_command(
    OUTPUT ${E_HEADER}
    COMMAND ${CMAKE_COMMAND} -DOUT=${E_HEADER} -DFILES=${files} -DNAMESPACE=${E_NAMESPACE}
            -P ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
    VERBATIM
    DEPENDS ${E_FILES} ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
    COMMENT "${E_COMMENT}")
endfunction()
