#pragma once
// File-mode checks of the tests: a permissive umask for the scope of a test
// (what a service started from a login shell may have), and a file's mode.
// Header-only.
#include <sys/stat.h>

#include <string>

namespace rehab::testing {

class ScopedUmask {
 public:
  explicit ScopedUmask(mode_t mask) : old_(::umask(mask)) {}
  ~ScopedUmask() { ::umask(old_); }
  ScopedUmask(const ScopedUmask&) = delete;
  ScopedUmask& operator=(const ScopedUmask&) = delete;

 private:
  mode_t old_;
};

// Permission bits of path (07777), or -1 when it does not exist.
inline int mode_of(const std::string& path) {
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0) return -1;
  return static_cast<int>(st.st_mode & 07777);
}

}  // namespace rehab::testing
