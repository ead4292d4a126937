#pragma once
// Where RehabLink's installed read-only data lives (the DDS profiles, ...):
// <prefix>/share/rehablink, found from the running executable as
// <dir of /proc/self/exe>/../share/rehablink. The same holds in the build
// tree: executables are in build/bin, build/tests, build/bench and the build
// copies the data into build/share/rehablink. No source-tree path is
// compiled into any binary.
//
// Not real-time safe (allocates, reads /proc); call at set-up. Thread-safe.
#include <unistd.h>

#include <filesystem>
#include <string>
#include <system_error>

namespace rehab {

// The data directory beside the running executable ("" when /proc/self/exe
// cannot be read).
inline std::string installed_data_dir() {
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec || exe.empty()) return {};
  return (exe.parent_path().parent_path() / "share" / "rehablink").string();
}

// <installed_data_dir>/<name> when that file exists, else "".
inline std::string installed_data_file(const std::string& name) {
  const std::string dir = installed_data_dir();
  if (dir.empty()) return {};
  std::error_code ec;
  const auto p = std::filesystem::path(dir) / name;
  return std::filesystem::is_regular_file(p, ec) ? p.string() : std::string();
}

}  // namespace rehab
