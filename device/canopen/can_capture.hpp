#pragma once
// Bus capture: every frame the master's channel sends or receives, with its
// time, written as a pcap file (LINKTYPE_CAN_SOCKETCAN, 227: what
// Wireshark / tshark read, nanosecond time stamps) or as a candump log
// ("(1700000000.000123) can0 181#3712000000000000", what canplayer and
// log2long read).
//
//   auto cap = can::CanCapture::open("bus.pcap", can::CaptureFormat::pcap, "can0");
//   auto ch = std::make_unique<can::CapturingChannel>(std::move(inner), **cap);
//
// Off the real-time path: the channel's send() / receive() push a fixed-size
// record into a lock-free SPSC queue (no allocation, no lock, no system
// call); a writer thread of the capture drains it, puts the frames in time
// order (a frame received is recorded when the master reads it, up to a few
// cycles after it was on the wire) and writes them. A full queue drops the
// frame and counts it (dropped()); the file is never allowed to slow the bus.
//
// Threads: one producer at a time (the master's channel has one owner at a
// time: the cycle, the keep-alive thread, set-up, handed over with
// acquire/release); the writer thread is the consumer. close() (or the
// destructor) stops the writer after it has written everything queued.
#include <array>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "device/canopen/can_channel.hpp"
#include "device/core/result.hpp"
#include "device/core/spsc_queue.hpp"

namespace rehab::can {

enum class CaptureFormat : std::uint8_t { pcap, candump };

// The file formats, as pure functions (unit-tested; used by the writer,
// which therefore does not allocate per frame).
inline constexpr std::size_t kPcapHeaderBytes = 24;
inline constexpr std::size_t kPcapRecordBytes = 32;
inline constexpr std::size_t kCandumpLineMax = 64;  // with an interface name of up to 15 characters
// pcap global header: magic a1b23c4d (nanosecond time stamps), v2.4, snaplen 16, link type 227.
[[nodiscard]] std::array<std::uint8_t, kPcapHeaderBytes> pcap_file_header() noexcept;
// One record: 16-byte header (UTC seconds, nanoseconds, lengths) and the
// 16-byte struct can_frame (can_id in network byte order with the EFF / RTR
// flags, length, three reserved bytes, eight data bytes).
[[nodiscard]] std::array<std::uint8_t, kPcapRecordBytes> pcap_record(const CanFrame& f, std::int64_t utc_ns) noexcept;
// "(seconds.microseconds) iface id#data\n" with a 3- or 8-digit id, "R" for
// RTR, into `out`; returns its length (the interface name is cut to 15 characters).
std::size_t candump_line(const CanFrame& f, std::int64_t utc_ns, const std::string& iface,
                         std::array<char, kCandumpLineMax>& out) noexcept;

class CanCapture {
 public:
  // Creates (truncates) the file and starts the writer thread (set-up).
  // `iface` names the bus in candump lines. `capacity`: queued frames (a
  // 1 kHz ULRR bus carries about 8 frames per ms).
  [[nodiscard]] static Result<std::unique_ptr<CanCapture>> open(const std::string& path, CaptureFormat format,
                                                               std::string iface, std::size_t capacity = 1u << 16);
  ~CanCapture();
  CanCapture(const CanCapture&) = delete;
  CanCapture& operator=(const CanCapture&) = delete;

  // Cycle path (the channel's send / receive): no allocation, no lock, no system call.
  void record(const CanFrame& f) noexcept;
  // Writes everything queued and closes the file (set-up / shutdown). The
  // first write error, if any, e.g. "bus.pcap: No space left on device".
  Status close();

  [[nodiscard]] std::uint64_t recorded() const noexcept { return recorded_.load(std::memory_order_relaxed); }
  [[nodiscard]] std::uint64_t dropped() const noexcept { return queue_.dropped(); }
  [[nodiscard]] std::uint64_t written() const noexcept { return written_.load(std::memory_order_relaxed); }
  [[nodiscard]] const std::string& path() const noexcept { return path_; }

 private:
  CanCapture(std::string path, CaptureFormat format, std::string iface, std::size_t capacity, std::FILE* f);
  void writer_loop();
  void write_frame(const CanFrame& f);

  std::string path_;
  CaptureFormat format_;
  std::string iface_;
  std::FILE* file_;
  std::int64_t utc_minus_mono_ns_;  // time stamps are monotonic; files carry UTC
  SpscQueue<CanFrame> queue_;
  std::atomic<std::uint64_t> recorded_{0};
  std::atomic<std::uint64_t> written_{0};
  std::atomic<bool> run_{true};
  std::mutex error_mu_;
  std::string error_;  // first write error (writer thread)
  std::thread writer_;
};

// A channel that records what passes through it: every frame it sends
// successfully and every frame it receives (error frames are not data and
// are not recorded). Everything else is the inner channel's.
class CapturingChannel final : public CanChannel {
 public:
  CapturingChannel(std::unique_ptr<CanChannel> inner, CanCapture& capture) noexcept
      : inner_(std::move(inner)), capture_(capture) {}
  std::error_code send(const CanFrame& frame) noexcept override;
  std::error_code receive(CanFrame& out, std::chrono::nanoseconds timeout) noexcept override;
  std::error_code set_filters(std::span<const CanFilter> filters) override { return inner_->set_filters(filters); }
  [[nodiscard]] BusState bus_state() const noexcept override { return inner_->bus_state(); }
  [[nodiscard]] CanCounters counters() const noexcept override { return inner_->counters(); }

 private:
  std::unique_ptr<CanChannel> inner_;
  CanCapture& capture_;
};

}  // namespace rehab::can
