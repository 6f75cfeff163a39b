# goniod's unit, user, tmpfiles and udev rules (README.md here). The unit names the installed goniod; the
# build's copy (for systemd-analyze verify in the tests) names the built one.
include(GNUInstallDirs)
set(GONIOD_PATH ${CMAKE_INSTALL_FULL_BINDIR}/goniod)
configure_file(goniod.service.in ${CMAKE_CURRENT_BINARY_DIR}/goniod.service @ONLY)
set(GONIOD_PATH ${PROJECT_BINARY_DIR}/daemon/goniod)
configure_file(goniod.service.in ${CMAKE_CURRENT_BINARY_DIR}/verify/goniod.service @ONLY)

install(FILES ${CMAKE_CURRENT_BINARY_DIR}/goniod.service DESTINATION lib/systemd/system)
install(FILES gonio.sysusers DESTINATION lib/sysusers.d RENAME gonio.conf)
install(FILES gonio.tmpfiles DESTINATION lib/tmpfiles.d RENAME gonio.conf)
install(FILES 60-gonio.rules DESTINATION lib/udev/rules.d)
install(FILES ${PROJECT_SOURCE_DIR}/config/goniod.toml DESTINATION ${CMAKE_INSTALL_FULL_SYSCONFDIR}/gonio)
