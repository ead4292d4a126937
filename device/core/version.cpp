#include "device/core/version.hpp"

#include <link.h>

#include <filesystem>
#include <system_error>

namespace rehab::version {

namespace detail {
// Defined in the build tree's rehab_git_commit.cpp (cmake/RehabVersion.cmake):
// the only file that changes with a new commit.
extern const char* const git_commit;
}  // namespace detail

const char* project() noexcept { return REHAB_PROJECT_VERSION; }

const char* commit() noexcept { return detail::git_commit; }

namespace {

int find_fastrtps(dl_phdr_info* info, std::size_t, void* data) {
  const std::string_view name = info->dlpi_name != nullptr ? info->dlpi_name : "";
  const auto slash = name.rfind('/');
  const std::string_view file = slash == std::string_view::npos ? name : name.substr(slash + 1);
  if (!file.starts_with("libfastrtps.so")) return 0;
  *static_cast<std::string*>(data) = std::string(name);
  return 1;
}

}  // namespace

std::string fastdds_version_of(const std::filesystem::path& library) {
  // The patched build lives in a prefix named fastdds-<version>
  // (deploy/fastdds/build-fastdds): that name carries the patch series.
  std::string prefix;  // the innermost such directory
  for (const auto& part : library.parent_path()) {
    const std::string s = part.string();
    if (s.starts_with("fastdds-") && s.size() > 8) prefix = s.substr(8);
  }
  if (!prefix.empty()) return prefix;
  // Otherwise the file's own version, libfastrtps.so.2.9.1.
  const std::string file = library.filename().string();
  const std::string_view stem = "libfastrtps.so.";
  if (file.starts_with(stem) && file.size() > stem.size()) return file.substr(stem.size());
  return file;
}

std::string fastdds() {
  std::string loaded;
  dl_iterate_phdr(find_fastrtps, &loaded);
  if (loaded.empty()) return "not loaded";
  std::error_code ec;
  std::filesystem::path real = std::filesystem::canonical(loaded, ec);  // libfastrtps.so.2.9 -> .so.2.9.1
  if (ec) real = loaded;
  return fastdds_version_of(real);
}

std::string line(std::string_view tool) {
  std::string s(tool);
  s += ' ';
  s += project();
  s += " (git ";
  s += commit();
  s += ", Fast DDS ";
  s += fastdds();
  s += ')';
  return s;
}

}  // namespace rehab::version
