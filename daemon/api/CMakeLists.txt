# gonio::api: goniod's HTTP API (REST, events, the Unix socket) and its client, on cpp-httplib.
# httplib stays out of the public headers: Debian builds it as a library whose ABI depends on
# the defines its pkg-config file gives, so every user of httplib.h must take them from there.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)  # sd_notify: service.h
find_package(OpenSSL 3 REQUIRED)  # TLS on goniod's listeners (src/connections.cpp)

# The OpenAPI document, embedded: a change to openapi.json re-runs CMake and rebuilds.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/openapi.json GONIO_OPENAPI_JSON)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/openapi.json)
configure_file(src/openapi.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/openapi.cpp @ONLY)

# The dashboard (GET /): plain files, no build step of their own, embedded as string constants.
set(dashboard_paths)
foreach(f index.html dashboard.js dashboard.css)
  list(APPEND dashboard_paths ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/${f})
endforeach()
set(dashboard_header ${CMAKE_CURRENT_BINARY_DIR}/generated/gonio_dashboard.h)
gonio_embed_files(HEADER ${dashboard_header} NAMESPACE gonio::api::dashboard FILES ${dashboard_paths}
                  COMMENT "Embedding the dashboard")

gonio_add_module(NAME api
  SOURCES src/access.cpp src/event_bus.cpp src/connections.cpp src/server.cpp src/client.cpp src/ctl.cpp src/service.cpp ${CMAKE_CURRENT_BINARY_DIR}/openapi.cpp
          ${dashboard_header}
  PUBLIC gonio::daemon nlohmann_json::nlohmann_json
  PRIVATE PkgConfig::HTTPLIB PkgConfig::SYSTEMD OpenSSL::SSL)
target_include_directories(gonio_api PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
