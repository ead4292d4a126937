#pragma once
// SDO client (CiA 301): expedited and segmented upload/download to one
// server node, with per-frame timeout and toggle-bit checks. Errors are
// std::error_codes in sdo_category() whose value is the CiA abort code
// (received from the server, or raised here: 0x05040000 timeout,
// 0x05030000 toggle bit, 0x05040001 bad command, 0x06070010 length...).
// When the client detects the error it also sends the abort to the server.
//
// Two layers:
//  - the non-blocking state machine (start_*, on_frame, poll) that never
//    allocates; the caller owns the buffers;
//  - blocking helpers (upload, download, read<T>, write<T>) for set-up:
//    they poll the channel with short waits until the transfer ends or
//    times out. Frames that are not for this client are handed to the
//    frame sink (the master uses it to keep heartbeats and boot-ups).
//
// Thread-safety: one thread at a time.
#include <chrono>
#include <cstdint>
#include <cstring>
#include <functional>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include "device/canopen/can_channel.hpp"
#include "device/canopen/protocol.hpp"
#include "device/canopen/sdo_abort.hpp"
#include "device/core/result.hpp"

namespace rehab::canopen {

class SdoClient {
 public:
  SdoClient(can::CanChannel& channel, NodeId server, std::chrono::nanoseconds timeout = std::chrono::milliseconds(100));

  // --- non-blocking state machine ------------------------------------------
  // Start reading object index:sub into `dest` (the value may be shorter).
  std::error_code start_upload(std::uint16_t index, std::uint8_t sub, std::span<std::uint8_t> dest,
                               std::int64_t now_ns) noexcept;
  // Start writing `src` (1 byte or more; <= 4 goes expedited) to index:sub.
  // `src` must stay valid until the transfer ends.
  std::error_code start_download(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> src,
                                 std::int64_t now_ns) noexcept;
  // Offer a received frame; returns true when it was this server's SDO response.
  bool on_frame(const can::CanFrame& f, std::int64_t now_ns) noexcept;
  // Check the timeout; call periodically while busy().
  void poll(std::int64_t now_ns) noexcept;
  // Abort the running transfer locally and tell the server.
  void abort(SdoAbort code) noexcept;

  [[nodiscard]] bool busy() const noexcept { return state_ != State::idle; }
  [[nodiscard]] std::error_code result() const noexcept { return result_; }  // of the last transfer
  [[nodiscard]] std::size_t transferred() const noexcept { return done_; }   // bytes uploaded/downloaded
  [[nodiscard]] NodeId server() const noexcept { return server_; }

  // --- blocking helpers (set-up only) ----------------------------------------
  [[nodiscard]] Result<std::vector<std::uint8_t>> upload(std::uint16_t index, std::uint8_t sub,
                                                         std::size_t max_size = 1024);
  [[nodiscard]] Status download(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> data);

  // Typed access; read<T> fails with 0x06070010 when the size differs from sizeof(T).
  template <class T>
  [[nodiscard]] Result<T> read(std::uint16_t index, std::uint8_t sub) {
    static_assert(std::is_arithmetic_v<T>);
    auto bytes = upload(index, sub, sizeof(T) + 8);
    if (!bytes) return tl::unexpected(bytes.error());
    if (bytes->size() != sizeof(T)) {
      return error(SdoAbort::length_mismatch,
                   describe("upload", index, sub) + ": expected " + std::to_string(sizeof(T)) + " bytes, got " +
                       std::to_string(bytes->size()));
    }
    T v{};
    std::memcpy(&v, bytes->data(), sizeof(T));  // host is little-endian like CANopen (checked in .cpp)
    return v;
  }
  template <class T>
  [[nodiscard]] Status write(std::uint16_t index, std::uint8_t sub, T value) {
    static_assert(std::is_arithmetic_v<T>);
    std::uint8_t b[sizeof(T)];
    std::memcpy(b, &value, sizeof(T));
    return download(index, sub, std::span<const std::uint8_t>(b, sizeof(T)));
  }

  // Called on every wait step of a blocking helper (e.g. to step simulated
  // nodes in a single-threaded test). Empty by default.
  void set_idle_hook(std::function<void()> hook) { idle_ = std::move(hook); }
  // Receives frames that arrive during a blocking helper but are not ours.
  void set_frame_sink(std::function<void(const can::CanFrame&)> sink) { sink_ = std::move(sink); }
  void set_timeout(std::chrono::nanoseconds t) noexcept { timeout_ns_ = t.count(); }
  // Longest wait for a response between idle-hook calls (default: 50 us with a hook, else 1 ms).
  void set_idle_wait(std::chrono::nanoseconds w) noexcept { idle_wait_ns_ = w.count(); }
  // The blocking helpers' clock (ns; timeouts, frame times): CLOCK_MONOTONIC
  // unless set (Master::set_clock). It must not throw.
  void set_clock(std::function<std::int64_t()> clock) { clock_ = std::move(clock); }

 private:
  enum class State : std::uint8_t { idle, upload_init, upload_segment, download_init, download_segment };
  std::error_code send(const std::array<std::uint8_t, 8>& bytes) noexcept;
  void finish(std::error_code ec) noexcept;
  void fail_and_abort(SdoAbort code) noexcept;
  bool abort_with(SdoAbort code) noexcept;  // fail_and_abort, then "frame consumed"
  void send_next_download_segment() noexcept;
  std::error_code run_blocking();
  std::string describe(const char* what, std::uint16_t index, std::uint8_t sub) const;

  can::CanChannel& ch_;
  NodeId server_;
  std::int64_t timeout_ns_;
  State state_ = State::idle;
  std::uint16_t index_ = 0;
  std::uint8_t sub_ = 0;
  bool toggle_ = false;
  std::int64_t deadline_ = 0;
  std::span<std::uint8_t> dest_;
  std::span<const std::uint8_t> src_;
  std::size_t done_ = 0;
  std::size_t expected_ = 0;   // indicated size (upload), 0 = not indicated
  bool size_known_ = false;
  std::size_t last_chunk_ = 0;  // bytes of the segment in flight (download)
  std::error_code result_;
  std::function<void()> idle_;
  std::int64_t idle_wait_ns_ = 0;  // 0: default
  std::function<void(const can::CanFrame&)> sink_;
  std::function<std::int64_t()> clock_;  // empty: mono_ns()
  [[nodiscard]] std::int64_t now() const noexcept;
};

}  // namespace rehab::canopen
