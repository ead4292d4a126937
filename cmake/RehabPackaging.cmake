# Install rules of everything that is not an executable, man pages, and the
# Debian packages (CPack DEB), one per kind of host (docs/deployment.md,
# "Packages"):
#   rehablink-common  the patched Fast DDS runtime (private: <prefix>/lib/rehablink,
#                     reached by the binaries' RUNPATH $ORIGIN/../lib/rehablink),
#                     the DDS profiles, the service account and directories
#                     (sysusers.d, tmpfiles.d), rehab-pki and its check timer, the docs
#   rehablink-device  rehab-device, rehab-display and their units
#   rehablink-clinic  rehab-clinic, rehab-recorder, rehab-calibrate, rehab-bridge and their units
#   rehablink-tools   rehab-console, rehab-review, rehab-cmd, rehab-kin
# Built by `cmake --build build --target package` (packages in build/).
# Executables are installed by rehab_executable (cmake/RehabOptions.cmake).

find_program(REHAB_HELP2MAN help2man)
if(NOT REHAB_HELP2MAN)
  message(STATUS "help2man not found: no man pages (deploy/install-deps installs it)")
endif()

# One line each for the man pages' NAME section.
set(REHAB_SUMMARY_rehab-device "RehabLink device service: robot hardware, real-time control, safety, DDS")
set(REHAB_SUMMARY_rehab-display "RehabLink patient display: live guide, Pause and Stop in the browser")
set(REHAB_SUMMARY_rehab-clinic "RehabLink prescription manager: storage, DDS, HTTP(S) API and web console")
set(REHAB_SUMMARY_rehab-recorder "RehabLink recorder: stores every session, movement-quality metrics")
set(REHAB_SUMMARY_rehab-calibrate "RehabLink calibration: home-posture encoder offsets from motion capture")
set(REHAB_SUMMARY_rehab-bridge "RehabLink live device data for Foxglove (read-only WebSocket)")
set(REHAB_SUMMARY_rehab-console "RehabLink therapist command line over the clinic API or database")
set(REHAB_SUMMARY_rehab-review "RehabLink session review: metrics, trends, CSV/MCAP export, HTML reports")
set(REHAB_SUMMARY_rehab-cmd "RehabLink operator tool: send one exercise command to a device")
set(REHAB_SUMMARY_rehab-kin "RehabLink kinematics of SPINDLE and the ULRR")
set(REHAB_SUMMARY_rehab-pki "RehabLink DDS-Security and web PKI of a clinic (openssl)")

# rehab_man_page(<executable> <component> [<program file> <target making it>]):
# <exe>.1 from its --help and --version (help2man), rebuilt when the
# executable is, installed with it; and its bash completion (long options
# read from --help by bash-completion). The file and target default to the
# executable target's.
function(rehab_man_page name component)
  set(_program $<TARGET_FILE:${name}>)
  set(_depends ${name})
  if(ARGC GREATER 3)
    set(_program ${ARGV2})
    set(_depends ${ARGV2} ${ARGV3})
  endif()
  install(FILES ${PROJECT_SOURCE_DIR}/deploy/package/bash-completion
    DESTINATION ${CMAKE_INSTALL_DATADIR}/bash-completion/completions RENAME ${name} COMPONENT ${component})
  if(NOT REHAB_HELP2MAN)
    return()
  endif()
  set(_summary "${REHAB_SUMMARY_${name}}")
  if(_summary STREQUAL "")
    set(_summary "RehabLink ${name}")
  endif()
  set(_out ${PROJECT_BINARY_DIR}/man/${name}.1)
  add_custom_command(OUTPUT ${_out}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/man
    COMMAND ${REHAB_HELP2MAN} --no-info --no-discard-stderr --section=1 --source=RehabLink
            "--name=${_summary}" --output=${_out} ${_program}
    DEPENDS ${_depends}
    COMMENT "man page of ${name} (help2man)"
    VERBATIM)
  add_custom_target(${name}_man ALL DEPENDS ${_out})
  install(FILES ${_out} DESTINATION ${CMAKE_INSTALL_MANDIR}/man1 COMPONENT ${component})
endfunction()

set(_deploy ${PROJECT_SOURCE_DIR}/deploy)
# The units' Documentation= names /usr/share/doc/rehablink.
set(REHAB_DOCDIR ${CMAKE_INSTALL_DATADIR}/doc/rehablink)
# systemd's own directories under the prefix (/usr/lib/... in the packages).
set(REHAB_UNITDIR lib/systemd/system)

# ---- rehablink-common ---------------------------------------------------------
install(FILES ${_deploy}/systemd/rehablink.sysusers DESTINATION lib/sysusers.d RENAME rehablink.conf COMPONENT common)
install(FILES ${_deploy}/systemd/rehablink.tmpfiles DESTINATION lib/tmpfiles.d RENAME rehablink.conf COMPONENT common)
# rehab-pki with its --version line (release and commit) filled in.
set(_pki ${PROJECT_BINARY_DIR}/package/bin/rehab-pki)
set(_git_cpp ${PROJECT_BINARY_DIR}/generated/rehab_git_commit.cpp)
add_custom_command(OUTPUT ${_pki}
  COMMAND ${CMAKE_COMMAND} -DINPUT=${_deploy}/security/rehab-pki -DOUTPUT=${_pki} -DVERSION=${PROJECT_VERSION}
          -DGIT_CPP=${_git_cpp} -P ${PROJECT_SOURCE_DIR}/cmake/RehabPkiVersion.cmake
  DEPENDS ${_deploy}/security/rehab-pki ${_git_cpp} ${PROJECT_SOURCE_DIR}/cmake/RehabPkiVersion.cmake
  COMMENT "rehab-pki with its version line"
  VERBATIM)
add_custom_target(rehab_pki_installed ALL DEPENDS ${_pki})
add_dependencies(rehab_pki_installed rehab_version_git)
install(PROGRAMS ${_pki} DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT common)
rehab_man_page(rehab-pki common ${_pki} rehab_pki_installed)
install(FILES ${_deploy}/systemd/rehab-pki-check@.service ${_deploy}/systemd/rehab-pki-check@.timer
  DESTINATION ${REHAB_UNITDIR} COMPONENT common)
# rehab-pki's templates (it finds them beside itself or in <prefix>/share/rehablink/security).
install(FILES ${_deploy}/security/governance.xml.in DESTINATION ${CMAKE_INSTALL_DATADIR}/rehablink/security COMPONENT common)
install(DIRECTORY ${_deploy}/security/roles DESTINATION ${CMAKE_INSTALL_DATADIR}/rehablink/security COMPONENT common)
install(FILES ${PROJECT_SOURCE_DIR}/README.md ${PROJECT_SOURCE_DIR}/docs/architecture.md
  ${PROJECT_SOURCE_DIR}/docs/deployment.md ${PROJECT_SOURCE_DIR}/docs/device-service.md
  ${PROJECT_SOURCE_DIR}/docs/patient-display.md ${PROJECT_SOURCE_DIR}/docs/calibration.md
  DESTINATION ${REHAB_DOCDIR} COMPONENT common)
install(FILES ${_deploy}/clinic/README.md DESTINATION ${REHAB_DOCDIR} RENAME clinic-api.md COMPONENT common)
if(REHAB_FASTDDS_PATCHED)
  # The patched library in a directory named after its prefix (fastdds-<version>:
  # --version reads the patch series from it, device/core/version.cpp) and its
  # SONAME beside it, where the RUNPATH looks.
  get_filename_component(_fastdds_name "${REHAB_FASTDDS_LIBDIR}" DIRECTORY)
  get_filename_component(_fastdds_name "${_fastdds_name}" NAME)
  set(_fastdds_soname "libfastrtps.so.${fastrtps_VERSION_MAJOR}.${fastrtps_VERSION_MINOR}")
  file(REAL_PATH "${REHAB_FASTDDS_LIBDIR}/${_fastdds_soname}" _fastdds_real)
  get_filename_component(_fastdds_file "${_fastdds_real}" NAME)
  install(FILES "${_fastdds_real}" DESTINATION ${REHAB_FASTDDS_PRIVATE_LIBDIR}/${_fastdds_name} COMPONENT common)
  # Without its line tables and local symbols: 46 MB -> 9 MB (CPACK_STRIP_FILES
  # strips targets only).
  if(CMAKE_STRIP)
    install(CODE "execute_process(COMMAND \"${CMAKE_STRIP}\" --strip-unneeded
      \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/${REHAB_FASTDDS_PRIVATE_LIBDIR}/${_fastdds_name}/${_fastdds_file}\")"
      COMPONENT common)
  endif()
  file(MAKE_DIRECTORY ${PROJECT_BINARY_DIR}/package)
  file(CREATE_LINK "${_fastdds_name}/${_fastdds_file}" ${PROJECT_BINARY_DIR}/package/${_fastdds_soname} SYMBOLIC)
  install(FILES ${PROJECT_BINARY_DIR}/package/${_fastdds_soname} DESTINATION ${REHAB_FASTDDS_PRIVATE_LIBDIR} COMPONENT common)
endif()

# ---- rehablink-device, rehablink-clinic: units and their example env files ----
foreach(_unit device display)
  install(FILES ${_deploy}/systemd/rehab-${_unit}.service DESTINATION ${REHAB_UNITDIR} COMPONENT device)
  install(FILES ${_deploy}/systemd/rehab-${_unit}.env.example DESTINATION ${REHAB_DOCDIR}/examples COMPONENT device)
endforeach()
foreach(_unit clinic recorder calibrate)
  install(FILES ${_deploy}/systemd/rehab-${_unit}.service DESTINATION ${REHAB_UNITDIR} COMPONENT clinic)
  install(FILES ${_deploy}/systemd/rehab-${_unit}.env.example DESTINATION ${REHAB_DOCDIR}/examples COMPONENT clinic)
endforeach()
install(FILES ${_deploy}/clinic/rehab-clinic.toml DESTINATION ${REHAB_DOCDIR}/examples COMPONENT clinic)
# The web console's page is embedded in rehab-clinic; a copy for --web-dir.
# The same files as clinic/web/CMakeLists.txt's REHAB_WEB_FILES.
install(FILES ${PROJECT_SOURCE_DIR}/clinic/web/index.html ${PROJECT_SOURCE_DIR}/clinic/web/app.js
  ${PROJECT_SOURCE_DIR}/clinic/web/style.css ${PROJECT_SOURCE_DIR}/clinic/web/calibration.js
  ${PROJECT_SOURCE_DIR}/clinic/web/calibration.css DESTINATION ${CMAKE_INSTALL_DATADIR}/rehablink/web COMPONENT clinic)

# ---- CPack ----------------------------------------------------------------------
if(NOT REHAB_FASTDDS_PATCHED)
  message(STATUS "Packages: not with Debian's unpatched Fast DDS (-DREHAB_USE_PATCHED_FASTDDS=ON builds them)")
  return()
endif()
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME rehablink)
set(CPACK_PACKAGE_VENDOR "RehabLink")
set(CPACK_PACKAGE_CONTACT "RehabLink maintainers <rehablink@localhost>")
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "Robot-assisted upper-limb rehabilitation platform")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_PACKAGE_DIRECTORY ${PROJECT_BINARY_DIR}/package)
# Stripped binaries (the build tree keeps the line tables); 40 MB less per package set.
set(CPACK_STRIP_FILES ON)
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_COMPONENTS_ALL common device clinic tools)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION misc)
# Dependencies of every ELF file from dpkg-shlibdeps. The private libfastrtps
# is found in the build's prefix and mapped to rehablink-common by a
# shlibs.local (cmake/RehabShlibsLocal.cmake): Debian's libfastrtps2.9 is
# never a dependency.
set(_same "rehablink-common (= ${PROJECT_VERSION})")
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS_PRIVATE_DIRS "${REHAB_FASTDDS_LIBDIR}")
set(CPACK_REHAB_FASTDDS_SHLIBS_LINE "libfastrtps ${fastrtps_VERSION_MAJOR}.${fastrtps_VERSION_MINOR} ${_same}")
set(CPACK_PRE_BUILD_SCRIPTS ${PROJECT_SOURCE_DIR}/cmake/RehabShlibsLocal.cmake)
set(CPACK_DEBIAN_COMMON_PACKAGE_NAME rehablink-common)
set(CPACK_DEBIAN_COMMON_PACKAGE_DEPENDS "openssl, systemd")
set(CPACK_COMPONENT_COMMON_DESCRIPTION "RehabLink: shared runtime of every host\n"
  "RehabLink's patched Fast DDS 2.9.1 (${_fastdds_name}, private to RehabLink), the DDS profiles,\n"
  "the rehablink service account and directories, rehab-pki and the documentation.")
set(CPACK_DEBIAN_DEVICE_PACKAGE_NAME rehablink-device)
set(CPACK_COMPONENT_DEVICE_DESCRIPTION "RehabLink: the robot's host at home\n"
  "rehab-device (real-time control, safety, DDS) and rehab-display (the patient's screen), with their systemd units.")
set(CPACK_DEBIAN_CLINIC_PACKAGE_NAME rehablink-clinic)
# Local days of the clinic and its patients: the system tzdata (device/core/civil_zone.hpp).
set(CPACK_DEBIAN_CLINIC_PACKAGE_DEPENDS tzdata)
set(CPACK_COMPONENT_CLINIC_DESCRIPTION "RehabLink: the clinic's services\n"
  "rehab-clinic (prescriptions, HTTPS API, web console), rehab-recorder, rehab-calibrate and rehab-bridge, with their systemd units.")
set(CPACK_DEBIAN_TOOLS_PACKAGE_NAME rehablink-tools)
set(CPACK_DEBIAN_TOOLS_PACKAGE_DEPENDS tzdata)
set(CPACK_COMPONENT_TOOLS_DESCRIPTION "RehabLink: therapists' and operators' tools\n"
  "rehab-console, rehab-review, rehab-cmd and rehab-kin.")
foreach(_c common device clinic)
  string(TOUPPER ${_c} _C)
  set(CPACK_DEBIAN_${_C}_PACKAGE_CONTROL_EXTRA ${_deploy}/package/${_c}/postinst)
endforeach()
include(CPack)
