# Which Fast DDS the build uses.
#   default                         RehabLink's patched build of Debian's 2.9.1,
#                                   ${REHAB_FASTDDS_ROOT}/fastdds-2.9.1+rehab.N with N
#                                   from deploy/fastdds/VERSION (deploy/install-deps
#                                   builds it with deploy/fastdds/build-fastdds)
#   -DREHAB_FASTDDS_PREFIX=DIR      another prefix build-fastdds installed
#   -DREHAB_USE_PATCHED_FASTDDS=OFF Debian's libfastrtps-dev (unpatched: the
#                                   regression tests of tests/fastdds fail there)
# With a patched prefix, binaries get an RPATH to its lib/ (installed ones to
# $ORIGIN/../lib/rehablink, where the packages ship it): Debian's library has
# the same SONAME and would be loaded otherwise. fastcdr and fastddsgen
# stay Debian's. Sets REHAB_FASTDDS_PATCHED, REHAB_FASTDDS_LIBDIR,
# REHAB_FASTDDS_BINDIR and REHAB_FASTDDS_TESTS_ENABLED.
set(REHAB_FASTDDS_PREFIX "" CACHE PATH "Fast DDS built by deploy/fastdds/build-fastdds (empty: this tree's version in REHAB_FASTDDS_ROOT)")
option(REHAB_USE_PATCHED_FASTDDS "Use RehabLink's patched Fast DDS (OFF: Debian's libfastrtps-dev)" ON)
set(REHAB_FASTDDS_ROOT "/opt/rehablink" CACHE PATH "Where build-fastdds installs fastdds-* prefixes")

set(_rehab_fastdds_prefix "${REHAB_FASTDDS_PREFIX}")
set(_rehab_build_fastdds "${PROJECT_SOURCE_DIR}/deploy/fastdds/build-fastdds")
if(_rehab_fastdds_prefix STREQUAL "" AND REHAB_USE_PATCHED_FASTDDS)
  # The prefix of this tree's patch series; build-fastdds --check compares
  # its build record with the series (a hash of VERSION, options, diffs).
  execute_process(COMMAND bash "${_rehab_build_fastdds}" --root "${REHAB_FASTDDS_ROOT}" --print-prefix
    OUTPUT_VARIABLE _rehab_fastdds_prefix OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _rc)
  if(NOT _rc EQUAL 0 OR _rehab_fastdds_prefix STREQUAL "")
    message(FATAL_ERROR "deploy/fastdds/build-fastdds --print-prefix failed")
  endif()
  execute_process(COMMAND bash "${_rehab_build_fastdds}" --root "${REHAB_FASTDDS_ROOT}" --check
    OUTPUT_QUIET ERROR_QUIET RESULT_VARIABLE _rc)
  if(NOT _rc EQUAL 0)
    message(FATAL_ERROR "RehabLink's patched Fast DDS ${_rehab_fastdds_prefix} is missing or was built from "
      "another patch series: run deploy/install-deps (or deploy/fastdds/build-fastdds) as root; "
      "-DREHAB_USE_PATCHED_FASTDDS=OFF builds against Debian's unpatched libfastrtps-dev")
  endif()
endif()

# A new patch series (VERSION, series) or a rebuilt prefix configures again.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
  "${PROJECT_SOURCE_DIR}/deploy/fastdds/VERSION" "${PROJECT_SOURCE_DIR}/deploy/fastdds/patches/series")
if(NOT _rehab_fastdds_prefix STREQUAL "" AND EXISTS "${_rehab_fastdds_prefix}/share/rehablink/fastdds-build.txt")
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${_rehab_fastdds_prefix}/share/rehablink/fastdds-build.txt")
endif()

# find_package caches where it found fastrtps: a changed choice (another
# prefix, or back to Debian's) must search again.
if(DEFINED _REHAB_FASTDDS_CHOSEN AND NOT "${_REHAB_FASTDDS_CHOSEN}" STREQUAL "${_rehab_fastdds_prefix}")
  unset(fastrtps_DIR CACHE)
endif()
set(_REHAB_FASTDDS_CHOSEN "${_rehab_fastdds_prefix}" CACHE INTERNAL "Fast DDS prefix of the last configure (empty: Debian's)")

set(REHAB_FASTDDS_PATCHED OFF)
set(REHAB_FASTDDS_LIBDIR "")
set(REHAB_FASTDDS_BINDIR "")
if(NOT _rehab_fastdds_prefix STREQUAL "")
  if(NOT EXISTS "${_rehab_fastdds_prefix}/lib/cmake/fastrtps/fastrtps-config.cmake")
    message(FATAL_ERROR "REHAB_FASTDDS_PREFIX=${_rehab_fastdds_prefix} holds no Fast DDS "
      "(no lib/cmake/fastrtps/fastrtps-config.cmake): run deploy/fastdds/build-fastdds")
  endif()
  # A cached fastrtps_DIR wins over PATHS: one outside the prefix (a cache
  # made for Debian's library before the choice was recorded) is searched again.
  if(fastrtps_DIR)
    get_filename_component(_dir "${fastrtps_DIR}" REALPATH)
    get_filename_component(_pre "${_rehab_fastdds_prefix}" REALPATH)
    string(FIND "${_dir}/" "${_pre}/" _at)
    if(NOT _at EQUAL 0)
      unset(fastrtps_DIR CACHE)
    endif()
  endif()
  find_package(fastrtps 2.9 REQUIRED CONFIG PATHS "${_rehab_fastdds_prefix}" NO_DEFAULT_PATH)
  set(REHAB_FASTDDS_PATCHED ON)
  get_filename_component(REHAB_FASTDDS_LIBDIR "${_rehab_fastdds_prefix}/lib" REALPATH)
  if(EXISTS "${_rehab_fastdds_prefix}/bin/fast-discovery-server")
    get_filename_component(REHAB_FASTDDS_BINDIR "${_rehab_fastdds_prefix}/bin" REALPATH)
  endif()
  list(APPEND CMAKE_BUILD_RPATH "${REHAB_FASTDDS_LIBDIR}")
  # Installed binaries load the private copy the packages ship beside them
  # (cmake/RehabPackaging.cmake), relative to themselves: <prefix>/lib/rehablink.
  set(REHAB_FASTDDS_PRIVATE_LIBDIR "lib/rehablink")
  list(APPEND CMAKE_INSTALL_RPATH "$ORIGIN/../${REHAB_FASTDDS_PRIVATE_LIBDIR}")
  set(_record "")
  if(EXISTS "${_rehab_fastdds_prefix}/share/rehablink/fastdds-build.txt")
    file(STRINGS "${_rehab_fastdds_prefix}/share/rehablink/fastdds-build.txt" _lines REGEX "^(debian_source|patches)=")
    string(REPLACE ";" ", " _record "${_lines}")
  endif()
  message(STATUS "Fast DDS: RehabLink's patched ${fastrtps_VERSION} in ${_rehab_fastdds_prefix} (${_record}); "
    "binaries load ${REHAB_FASTDDS_LIBDIR}")
else()
  find_package(fastrtps 2.9 REQUIRED)
  message(STATUS "Fast DDS: Debian's libfastrtps ${fastrtps_VERSION} (${fastrtps_DIR}), unpatched")
endif()

# The regression tests of the patches (tests/fastdds) fail against Debian's
# library: AUTO builds them only with the patched one.
set(REHAB_FASTDDS_TESTS AUTO CACHE STRING "Build tests/fastdds: AUTO (with a patched Fast DDS), ON, OFF")
set_property(CACHE REHAB_FASTDDS_TESTS PROPERTY STRINGS AUTO ON OFF)
if(REHAB_FASTDDS_TESTS STREQUAL "AUTO")
  set(REHAB_FASTDDS_TESTS_ENABLED ${REHAB_FASTDDS_PATCHED})
elseif(REHAB_FASTDDS_TESTS)
  set(REHAB_FASTDDS_TESTS_ENABLED ON)
else()
  set(REHAB_FASTDDS_TESTS_ENABLED OFF)
endif()
