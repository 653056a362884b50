# What `cmake --install` puts where, and the Debian packages CPack builds from it:
#
#   livemap-common  livemap-config, board profiles, config examples and reference, the livemap
#                   user (sysusers.d) and its directories (tmpfiles.d)
#   livemap-edge    livemap-edge, livemap-calib, livemap-provision, livemap-edge@.service,
#                   livemap-firstboot.service, livemap-update-health.service and RAUC's
#                   post-install handler (A/B units), the GPIO udev rule, the default cloud classifier
#   livemap-hub     livemap-hub, livemap-hub.service, the map page
#
# Build them with `cpack -G DEB` in the build directory (boards/common/build.sh --package).
# Installed binaries find their data relative to themselves (common/core/paths.hpp), so the
# packages are built from the ordinary build tree.
include(GNUInstallDirs)

install(TARGETS livemap-config RUNTIME DESTINATION bin COMPONENT common)
install(TARGETS livemap-edge livemap-calib livemap-provision RUNTIME DESTINATION bin COMPONENT edge)
install(TARGETS livemap-hub RUNTIME DESTINATION bin COMPONENT hub)

foreach(board rpi4 rpi5 jetson-orin-nano x86-generic)
  install(FILES boards/${board}/profile.yaml DESTINATION share/livemap/boards/${board} COMPONENT common)
endforeach()
install(FILES boards/x86-generic/rauc/system.conf boards/x86-generic/rauc/grub.cfg boards/x86-generic/rauc/README.md
        DESTINATION share/livemap/boards/x86-generic/rauc COMPONENT common)
install(FILES config/hub.yaml config/REFERENCE.md DESTINATION share/livemap/examples COMPONENT common)
install(DIRECTORY config/cameras config/sites config/dds DESTINATION share/livemap/examples COMPONENT common)
install(FILES systemd/livemap.sysusers DESTINATION lib/sysusers.d RENAME livemap.conf COMPONENT common)
install(FILES systemd/livemap.tmpfiles DESTINATION lib/tmpfiles.d RENAME livemap.conf COMPONENT common)
install(FILES README.md DESTINATION share/doc/livemap-common COMPONENT common)

install(FILES systemd/livemap-edge@.service systemd/livemap-firstboot.service systemd/livemap-update-health.service
        DESTINATION lib/systemd/system COMPONENT edge)
# A/B units updated with RAUC: the health check after boot and RAUC's post-install handler.
install(PROGRAMS systemd/livemap-update-health systemd/livemap-rauc-post-install DESTINATION lib/livemap COMPONENT edge)
install(FILES systemd/60-livemap-gpio.rules DESTINATION lib/udev/rules.d COMPONENT edge)
install(FILES README.md boards/README.md DESTINATION share/doc/livemap-edge COMPONENT edge)
if(TARGET livemap_sky_model)  # trained at build time when ../shared is present (edge/app)
  install(FILES ${CMAKE_BINARY_DIR}/share/sky/default-forest.yml DESTINATION share/livemap/sky COMPONENT edge)
endif()

install(FILES systemd/livemap-hub.service DESTINATION lib/systemd/system COMPONENT hub)
install(FILES README.md DESTINATION share/doc/livemap-hub COMPONENT hub)

set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME livemap)
set(CPACK_PACKAGE_VENDOR "livemap")
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "${PROJECT_DESCRIPTION}")
set(CPACK_PACKAGE_CONTACT "livemap developers <livemap@localhost>")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_COMPONENTS_ALL common edge hub)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
if(CMAKE_CROSSCOMPILING)
  # dpkg-shlibdeps reads the build machine's dpkg database, which holds no arm64 libraries:
  # boards/common/arm64-depends.sh writes Depends from the sysroot's shlibs after cpack.
  if(NOT CMAKE_SYSTEM_PROCESSOR STREQUAL "aarch64")
    message(FATAL_ERROR "livemap packages are cross-built for aarch64 only, not ${CMAKE_SYSTEM_PROCESSOR}")
  endif()
  set(CPACK_DEBIAN_PACKAGE_ARCHITECTURE arm64)
  set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS OFF)
else()
  set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
endif()
set(CPACK_DEBIAN_PACKAGE_SECTION misc)
set(CPACK_DEBIAN_COMMON_PACKAGE_NAME livemap-common)
set(CPACK_DEBIAN_EDGE_PACKAGE_NAME livemap-edge)
set(CPACK_DEBIAN_HUB_PACKAGE_NAME livemap-hub)
set(CPACK_DEBIAN_COMMON_PACKAGE_DEPENDS "systemd (>= 247)")
set(CPACK_DEBIAN_EDGE_PACKAGE_DEPENDS "livemap-common (= ${PROJECT_VERSION})")
set(CPACK_DEBIAN_HUB_PACKAGE_DEPENDS "livemap-common (= ${PROJECT_VERSION})")
set(CPACK_DEBIAN_EDGE_PACKAGE_RECOMMENDS "mtools")
set(CPACK_COMPONENT_COMMON_DESCRIPTION "livemap: board profiles, config tools and the livemap service user")
set(CPACK_COMPONENT_EDGE_DESCRIPTION "livemap edge unit: turns one street or sky camera into anonymous records for the hub")
set(CPACK_COMPONENT_HUB_DESCRIPTION "livemap hub: stores edge records in SQLite, infers traffic and clouds, serves the live map")
foreach(comp COMMON EDGE HUB)
  string(TOLOWER ${comp} dir)
  set(scripts)
  foreach(script postinst prerm postrm)
    if(EXISTS ${PROJECT_SOURCE_DIR}/systemd/debian/${dir}/${script})
      list(APPEND scripts ${PROJECT_SOURCE_DIR}/systemd/debian/${dir}/${script})
    endif()
  endforeach()
  set(CPACK_DEBIAN_${comp}_PACKAGE_CONTROL_EXTRA ${scripts})
  set(CPACK_DEBIAN_${comp}_PACKAGE_CONTROL_STRICT_PERMISSION ON)
endforeach()
include(CPack)
