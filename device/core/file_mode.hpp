#pragma once
// Permissions of files that hold patient data or secrets (databases, their
// -wal/-shm, backups, keys, tokens). Services started outside systemd run
// with the login umask (022): a file created by default would be readable
// by every local user. These helpers set exact modes, whatever the umask.
// POSIX only; thread-safe (no shared state); not for the real-time path.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <optional>
#include <string>
#include <system_error>
#include <vector>

#include "device/core/result.hpp"

namespace rehab::files {

// Owner read/write only: new databases, keys, tokens.
inline constexpr mode_t kPrivateMode = 0600;

// Creates `path` as an empty file with exactly `mode` when nothing exists
// there (O_EXCL, O_NOFOLLOW: an existing file or a planted symlink is never
// truncated or followed). Returns true if it created the file, false if
// something already existed at `path`.
inline Result<bool> create_private(const std::string& path, mode_t mode = kPrivateMode) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, mode);
  if (fd < 0) {
    if (errno == EEXIST) return false;
    const std::error_code ec(errno, std::generic_category());
    return error(ec, "cannot create " + path + ": " + ec.message());
  }
  // open() applied the umask; fchmod() does not.
  const bool ok = ::fchmod(fd, mode) == 0;
  const std::error_code ec(ok ? 0 : errno, std::generic_category());
  ::close(fd);
  if (!ok) return error(ec, "cannot set the mode of " + path + ": " + ec.message());
  return true;
}

// Clears the permission bits `strip` (default: everything for "other") of
// an existing file. Returns the previous mode when it changed something,
// nullopt when there was nothing to change or no file at `path`.
inline Result<std::optional<mode_t>> restrict_mode(const std::string& path, mode_t strip = S_IRWXO) {
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0) {
    if (errno == ENOENT) return std::optional<mode_t>{};
    const std::error_code ec(errno, std::generic_category());
    return error(ec, "cannot stat " + path + ": " + ec.message());
  }
  if (!S_ISREG(st.st_mode)) return std::optional<mode_t>{};
  const mode_t old = st.st_mode & 07777;
  if ((old & strip) == 0) return std::optional<mode_t>{};
  if (::chmod(path.c_str(), old & ~strip) != 0) {
    const std::error_code ec(errno, std::generic_category());
    return error(ec, "cannot restrict the mode of " + path + ": " + ec.message());
  }
  return std::optional<mode_t>{old};
}

// The mode as four octal digits ("0644"), for messages.
inline std::string octal(mode_t mode) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "%04o", static_cast<unsigned>(mode & 07777));
  return buf;
}

// A warning when users other than the file's owner and group may read a
// secret (password, key, token) file; empty when it is 0600/0640-like or
// cannot be stat'ed (the caller's read reports that).
inline std::string readable_by_others(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 || (st.st_mode & S_IROTH) == 0) return {};
  return path + " is readable by every user (mode " + octal(st.st_mode) + "): chmod 0600 " + path;
}

// A SQLite database about to be opened for writing: created empty with
// kPrivateMode when missing (SQLite gives the -wal and -shm it creates the
// database file's mode), and "other" permissions removed from the file and
// from an existing -wal, -shm or -journal. Group bits are kept: a site may
// have granted a group on purpose. Returns one line per file changed.
inline Result<std::vector<std::string>> prepare_private_database(const std::string& path) {
  std::vector<std::string> changed;
  auto made = create_private(path);
  if (!made) return tl::unexpected(made.error());
  for (const char* suffix : {"", "-wal", "-shm", "-journal"}) {
    const std::string p = path + suffix;
    auto old = restrict_mode(p);
    if (!old) return tl::unexpected(old.error());
    if (*old)
      changed.push_back(p + " was accessible to every user (mode " + octal(**old) + "); now " +
                        octal(**old & ~static_cast<mode_t>(S_IRWXO)));
  }
  return changed;
}

}  // namespace rehab::files
