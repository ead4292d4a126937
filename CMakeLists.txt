cmake_minimum_required(VERSION 3.22)
# RelWithDebInfo (the default) carries line tables only (-g1): backtraces,
# perf and sanitizer reports need no more, and full -g cost about 30 % of the
# build's compile time (measured on services/console/main.cpp: 26 s against 18 s).
# Set before project() so it seeds the cache; pass -DCMAKE_CXX_FLAGS_RELWITHDEBINFO
# (or use Debug) for variable-level debug information.
if(NOT DEFINED CMAKE_CXX_FLAGS_RELWITHDEBINFO)
  set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG" CACHE STRING "C++ flags of RelWithDebInfo builds")
endif()
if(NOT DEFINED CMAKE_C_FLAGS_RELWITHDEBINFO)
  set(CMAKE_C_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG" CACHE STRING "C flags of RelWithDebInfo builds")
endif()
project(RehabLink VERSION 0.1.0 LANGUAGES C CXX)

# RehabLink: robot-assisted upper-limb rehabilitation (SPINDLE and ULRR).
# Layout (docs/architecture.md): idl/ (the contract: DDS types; idl/contract their DDS-free vocabulary), device/ (the device-side
# libraries and the transports both sides use), clinic/ (the clinic-side
# libraries), services/ (one main.cpp per rehab-* executable), tests/, deploy/.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/lib)

option(REHAB_BUILD_TESTS "Build the GoogleTest suites" ON)
option(REHAB_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(REHAB_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(REHAB_WERROR "Treat warnings as errors in project code" OFF)
option(REHAB_FUZZ "Build libFuzzer targets (needs clang)" OFF)

list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
include(RehabOptions)

# Every dependency is found here, once; sub-directories only link the targets.
find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(fastcdr REQUIRED)
include(RehabFastDDS)  # Debian's Fast DDS, or RehabLink's patched build (deploy/fastdds)
include(RehabPackaging)  # install rules, man pages, the Debian packages (docs/deployment.md, "Packages")
find_package(Ceres REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(tl-expected REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(SQLite3 REQUIRED)
# Howard Hinnant's date/tz over the system tzdata (libhowardhinnant-date-dev):
# libstdc++ 12 has no std::chrono::zoned_time.
find_package(date REQUIRED CONFIG)
find_package(OpenSSL REQUIRED COMPONENTS Crypto SSL)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
pkg_check_modules(PQXX REQUIRED IMPORTED_TARGET libpqxx)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
if(REHAB_BUILD_TESTS)
  find_package(GTest REQUIRED)
  # Optional: the interoperability test against Cyclone DDS (tests/idl).
  find_package(CycloneDDS QUIET)
  enable_testing()
endif()
if(REHAB_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()

include(RehabIdl)

add_subdirectory(idl)
add_subdirectory(device)
add_subdirectory(clinic)
add_subdirectory(services)
if(REHAB_BUILD_TESTS OR REHAB_BUILD_BENCHMARKS)
  add_subdirectory(tests)
endif()
