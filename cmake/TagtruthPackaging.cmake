# Installation and the Debian package (cpack -G DEB).
#
#   cmake -S . -B build/release -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX=/usr
#   DESTDIR=$PWD/stage cmake --install build/release     # a staging root
#   (cd build/release && cpack -G DEB)                    # tagtruth_VERSION_ARCH.deb
#
# Installs the program (bin), the systemd unit (lib/systemd/system, its ExecStart naming
# the installed program), the example configuration as /etc/tagtruth/tagtruth.toml (a
# conffile: dpkg keeps the board's own edits on upgrade) and the docs (share/doc/tagtruth).
# Dependencies: dpkg-shlibdeps on the host; in a cross build (no dpkg database for the
# target's libraries) the list below, which scripts/test.sh checks against dpkg-shlibdeps
# on the host build.
include(GNUInstallDirs)

install(TARGETS tagtruth RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# The unit in packaging/ names /usr/local (the README's manual install); the installed
# one names the installed program and docs.
file(READ ${PROJECT_SOURCE_DIR}/packaging/tagtruth.service _tagtruth_unit)
string(REPLACE "/usr/local/bin/tagtruth" "${CMAKE_INSTALL_FULL_BINDIR}/tagtruth"
       _tagtruth_unit "${_tagtruth_unit}")
string(REPLACE "/usr/local/share/doc/tagtruth" "${CMAKE_INSTALL_FULL_DOCDIR}"
       _tagtruth_unit "${_tagtruth_unit}")
file(WRITE ${PROJECT_BINARY_DIR}/packaging/tagtruth.service "${_tagtruth_unit}")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
             ${PROJECT_SOURCE_DIR}/packaging/tagtruth.service)
# Debian 12 keeps systemd units in /lib/systemd/system (lintian: systemd-service-file-outside-lib).
set(TAGTRUTH_SYSTEMD_UNIT_DIR "/lib/systemd/system" CACHE PATH "Where the systemd unit goes")
install(FILES ${PROJECT_BINARY_DIR}/packaging/tagtruth.service
        DESTINATION ${TAGTRUTH_SYSTEMD_UNIT_DIR})

set(TAGTRUTH_CONFIG_DIR "/etc/tagtruth" CACHE PATH "Where the configuration goes")
install(FILES ${PROJECT_SOURCE_DIR}/examples/tagtruth.toml DESTINATION ${TAGTRUTH_CONFIG_DIR})

install(FILES ${PROJECT_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
if(IS_DIRECTORY ${PROJECT_SOURCE_DIR}/docs)
  # As docs/ beside the README, so that the README's links hold in the installed copy.
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR}/docs
          FILES_MATCHING PATTERN "*.md")
endif()
# Debian wants a copyright file and (a native package) changelog.gz in the doc folder.
install(FILES ${PROJECT_SOURCE_DIR}/packaging/copyright DESTINATION ${CMAKE_INSTALL_DOCDIR})
execute_process(COMMAND gzip -9 -n -c ${PROJECT_SOURCE_DIR}/packaging/changelog
                OUTPUT_FILE ${PROJECT_BINARY_DIR}/packaging/changelog.gz COMMAND_ERROR_IS_FATAL ANY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/packaging/changelog)
install(FILES ${PROJECT_BINARY_DIR}/packaging/changelog.gz DESTINATION ${CMAKE_INSTALL_DOCDIR})

# --- CPack: the .deb ----------------------------------------------------------------------
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME tagtruth)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_CONTACT "tagtruth maintainers <tagtruth@example.org>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
    "attitude truth system for CubeSat air-bearing testbeds")
# CPack writes the summary as the synopsis line, then these lines indented.
set(CPACK_DEBIAN_PACKAGE_DESCRIPTION
    "tagtruth measures a testbed's attitude from AprilTags seen by a camera
(V4L2 or libcamera), filters it with an EKF and sends it over UDP, serial
and MAVLink in real time; it also replays, reports and compares runs.")
set(CPACK_PACKAGING_INSTALL_PREFIX ${CMAKE_INSTALL_PREFIX})
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
set(CPACK_DEBIAN_PACKAGE_HOMEPAGE "https://example.org/tagtruth")
if(CMAKE_CROSSCOMPILING AND CMAKE_SYSTEM_PROCESSOR STREQUAL "aarch64")
  set(CPACK_DEBIAN_PACKAGE_ARCHITECTURE arm64)
endif()
# Runtime dependencies: the Debian 12 packages of the libraries the program links
# (readelf -d: NEEDED), as dpkg-shlibdeps gives them for the host build; the cross build
# (no dpkg database for the target's libraries) takes this list, which
# scripts/package-check.sh compares with dpkg-shlibdeps' on the host. adduser: postinst.
set(TAGTRUTH_DEB_LIBRARY_DEPENDS
  "libapriltag3 (>= 3.2.0)"
  "libc6 (>= 2.35)"
  "libcpp-httplib0.11 (>= 0.11.4+ds)"
  "libgcc-s1 (>= 3.4)"
  "libpng16-16 (>= 1.6.2-1)"
  "libstdc++6 (>= 12)"
  "libtomlplusplus3 (>= 3.2.0)"
  "libturbojpeg0 (>= 1:2.0.2)"
  "libyaml-cpp0.7 (>= 0.7.0)"
)
if(LIBCAMERA_FOUND)
  list(APPEND TAGTRUTH_DEB_LIBRARY_DEPENDS "libcamera0.0.3 (>= 0.0.3)")
endif()
list(JOIN TAGTRUTH_DEB_LIBRARY_DEPENDS ", " _tagtruth_deb_depends)
file(WRITE ${PROJECT_BINARY_DIR}/packaging/library-depends "${_tagtruth_deb_depends}\n")
if(CMAKE_CROSSCOMPILING)
  set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS OFF)
  set(CPACK_DEBIAN_PACKAGE_DEPENDS "adduser, ${_tagtruth_deb_depends}")
else()
  set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
  set(CPACK_DEBIAN_PACKAGE_DEPENDS "adduser")
endif()
# A stripped program in the package (the build tree keeps its symbols).
set(CPACK_STRIP_FILES ON)
# The service's user; its configuration is the board's to edit (a conffile).
configure_file(${PROJECT_SOURCE_DIR}/packaging/postinst.in ${PROJECT_BINARY_DIR}/packaging/postinst @ONLY)
file(WRITE ${PROJECT_BINARY_DIR}/packaging/conffiles "${TAGTRUTH_CONFIG_DIR}/tagtruth.toml\n")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    ${PROJECT_BINARY_DIR}/packaging/conffiles ${PROJECT_BINARY_DIR}/packaging/postinst)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
include(CPack)
