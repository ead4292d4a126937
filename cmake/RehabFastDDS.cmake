# Which Fast DDS the build uses.
#   default                        Debian's libfastrtps-dev (what CI builds)
#   -DREHAB_FASTDDS_PREFIX=DIR     RehabLink's patched build in DIR
#                                  (deploy/fastdds/build-fastdds installs it)
#   -DREHAB_USE_PATCHED_FASTDDS=ON the newest /opt/rehablink/fastdds-* there is
# With a patched prefix, binaries get an RPATH to its lib/: Debian's library
# has the same SONAME and would be loaded otherwise. fastcdr and fastddsgen
# stay Debian's. Sets REHAB_FASTDDS_PATCHED, REHAB_FASTDDS_LIBDIR and
# REHAB_FASTDDS_TESTS_ENABLED.
set(REHAB_FASTDDS_PREFIX "" CACHE PATH "Fast DDS built by deploy/fastdds/build-fastdds (empty: Debian's)")
option(REHAB_USE_PATCHED_FASTDDS "Use the newest /opt/rehablink/fastdds-* when REHAB_FASTDDS_PREFIX is empty" OFF)
set(REHAB_FASTDDS_ROOT "/opt/rehablink" CACHE PATH "Where REHAB_USE_PATCHED_FASTDDS looks for fastdds-* prefixes")

set(_rehab_fastdds_prefix "${REHAB_FASTDDS_PREFIX}")
if(_rehab_fastdds_prefix STREQUAL "" AND REHAB_USE_PATCHED_FASTDDS)
  # A prefix counts once build-fastdds finished it (its build record is written last).
  file(GLOB _candidates LIST_DIRECTORIES true "${REHAB_FASTDDS_ROOT}/fastdds-*")
  set(_complete)
  foreach(_c IN LISTS _candidates)
    if(EXISTS "${_c}/share/rehablink/fastdds-build.txt" AND EXISTS "${_c}/lib/cmake/fastrtps/fastrtps-config.cmake")
      list(APPEND _complete "${_c}")
    endif()
  endforeach()
  if(NOT _complete)
    message(FATAL_ERROR "REHAB_USE_PATCHED_FASTDDS=ON, but ${REHAB_FASTDDS_ROOT} has no complete fastdds-* prefix: "
      "run deploy/fastdds/build-fastdds, or give -DREHAB_FASTDDS_PREFIX=DIR")
  endif()
  # Natural order: fastdds-2.9.1+rehab.10 is newer than fastdds-2.9.1+rehab.9.
  list(SORT _complete COMPARE NATURAL ORDER DESCENDING)
  list(GET _complete 0 _rehab_fastdds_prefix)
endif()

# find_package caches where it found fastrtps: a changed choice (another
# prefix, or back to Debian's) must search again.
if(DEFINED _REHAB_FASTDDS_CHOSEN AND NOT "${_REHAB_FASTDDS_CHOSEN}" STREQUAL "${_rehab_fastdds_prefix}")
  unset(fastrtps_DIR CACHE)
endif()
set(_REHAB_FASTDDS_CHOSEN "${_rehab_fastdds_prefix}" CACHE INTERNAL "Fast DDS prefix of the last configure (empty: Debian's)")

set(REHAB_FASTDDS_PATCHED OFF)
set(REHAB_FASTDDS_LIBDIR "")
if(NOT _rehab_fastdds_prefix STREQUAL "")
  if(NOT EXISTS "${_rehab_fastdds_prefix}/lib/cmake/fastrtps/fastrtps-config.cmake")
    message(FATAL_ERROR "REHAB_FASTDDS_PREFIX=${_rehab_fastdds_prefix} holds no Fast DDS "
      "(no lib/cmake/fastrtps/fastrtps-config.cmake): run deploy/fastdds/build-fastdds")
  endif()
  find_package(fastrtps 2.9 REQUIRED CONFIG PATHS "${_rehab_fastdds_prefix}" NO_DEFAULT_PATH)
  set(REHAB_FASTDDS_PATCHED ON)
  get_filename_component(REHAB_FASTDDS_LIBDIR "${_rehab_fastdds_prefix}/lib" REALPATH)
  list(APPEND CMAKE_BUILD_RPATH "${REHAB_FASTDDS_LIBDIR}")
  list(APPEND CMAKE_INSTALL_RPATH "${REHAB_FASTDDS_LIBDIR}")
  set(_record "")
  if(EXISTS "${_rehab_fastdds_prefix}/share/rehablink/fastdds-build.txt")
    file(STRINGS "${_rehab_fastdds_prefix}/share/rehablink/fastdds-build.txt" _lines REGEX "^(debian_source|patches)=")
    string(REPLACE ";" ", " _record "${_lines}")
  endif()
  message(STATUS "Fast DDS: RehabLink's patched ${fastrtps_VERSION} in ${_rehab_fastdds_prefix} (${_record}); "
    "binaries load ${REHAB_FASTDDS_LIBDIR}")
else()
  find_package(fastrtps 2.9 REQUIRED)
  message(STATUS "Fast DDS: Debian's libfastrtps ${fastrtps_VERSION} (${fastrtps_DIR})")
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
