#pragma once
// What is installed: the one version line of every rehab-* executable
// (`--version`), and the version the review reports name.
//
//   rehab-review 0.1.0 (git 6105d29, Fast DDS 2.9.1+rehab.2)
//
// The version is CMake's project(VERSION); the commit is the source tree's
// at build time (a "-dirty" suffix when tracked files had changes, "unknown"
// when the tree is no git checkout, e.g. a source tarball); Fast DDS is the
// library this process has actually loaded, "not loaded" in tools that do
// not use DDS. Thread-safe; not real-time safe (line() allocates).
#include <filesystem>
#include <string>
#include <string_view>

namespace rehab::version {

// The project's version, "0.1.0" (static storage).
const char* project() noexcept;

// The git commit built, "6105d29", "6105d29-dirty" or "unknown" (static storage).
const char* commit() noexcept;

// The Fast DDS runtime loaded into this process: "2.9.1+rehab.2" (the
// patched build, named by its prefix fastdds-<version>), "2.9.1" (by the
// library file's name, e.g. Debian's), or "not loaded".
std::string fastdds();

// fastdds()'s reading of the library's resolved path: the innermost
// directory fastdds-<version>, else the file's suffix (libfastrtps.so.2.9.1
// gives "2.9.1"), else the file name.
std::string fastdds_version_of(const std::filesystem::path& library);

// "<tool> <project> (git <commit>, Fast DDS <fastdds>)".
std::string line(std::string_view tool);

}  // namespace rehab::version
