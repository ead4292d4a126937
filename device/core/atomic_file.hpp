#pragma once
// A file written whole or not at all, with an exact mode: the content goes to
// "<path>.partial", and commit() renames it over <path>. A failed or abandoned
// write removes the partial file and leaves whatever was at <path> as it was;
// a reader never sees half a file. The file is created with exactly `mode`
// whatever the umask (default owner-only: exports and reports hold patient
// data; a login umask of 022 would make them readable by every local user).
// Not thread-safe (one writer per object); not for the real-time path.
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

#include "device/core/file_mode.hpp"
#include "device/core/result.hpp"

namespace rehab::files {

class AtomicFile {
 public:
  explicit AtomicFile(std::string path, mode_t mode = kPrivateMode, std::ios::openmode how = std::ios::binary)
      : path_(std::move(path)), partial_(path_ + ".partial") {
    // A partial file left by a crashed run is replaced (never followed if it is a link).
    std::error_code ec;
    std::filesystem::remove(partial_, ec);
    auto made = create_private(partial_, mode);
    if (!made || !*made) {
      if (made) status_ = error(partial_ + ": cannot create (it appeared while being replaced)");
      else status_ = tl::unexpected(made.error());
      done_ = true;  // nothing of ours to remove
      return;
    }
    out_.open(partial_, how | std::ios::out | std::ios::trunc);
    if (!out_) status_ = error(partial_ + ": cannot open for writing");
  }
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  ~AtomicFile() { abandon(); }

  // The stream to write to; valid while opened().
  std::ofstream& out() { return out_; }
  bool opened() const { return status_.has_value(); }
  // Why the file could not be created, naming it.
  const Status& status() const { return status_; }

  // Flushes, checks every write succeeded and renames the file into place.
  Status commit() {
    if (!status_) return status_;
    out_.flush();
    const bool good = static_cast<bool>(out_);
    out_.close();
    if (!good) {
      abandon();
      return error(path_ + ": write failed (disk full?)");
    }
    std::error_code ec;
    std::filesystem::rename(partial_, path_, ec);
    if (ec) {
      abandon();
      return error(path_ + ": " + ec.message());
    }
    done_ = true;
    return {};
  }

  // Drops what was written (the partial file is removed); <path> is untouched.
  void abandon() {
    if (done_) return;
    done_ = true;
    if (out_.is_open()) out_.close();
    std::error_code ec;
    std::filesystem::remove(partial_, ec);
  }

 private:
  std::string path_, partial_;
  std::ofstream out_;
  Status status_{};
  bool done_ = false;
};

}  // namespace rehab::files
