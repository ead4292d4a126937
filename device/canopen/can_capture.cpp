#include "device/canopen/can_capture.hpp"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>

#include "device/core/clock.hpp"

namespace rehab::can {

namespace {

constexpr std::uint32_t kLinkTypeCanSocketCan = 227;
constexpr std::uint32_t kCanEffFlag = 0x8000'0000u;  // linux/can.h
constexpr std::uint32_t kCanRtrFlag = 0x4000'0000u;
// Frames reach the master's receive() a few cycles after they were on the
// wire: the writer holds them this long to write them in time order.
constexpr std::int64_t kReorderWindowNs = 200'000'000;

void put_le32(std::uint8_t* p, std::uint32_t x) noexcept {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(x >> (8 * i));
}
void put_le16(std::uint8_t* p, std::uint16_t x) noexcept {
  p[0] = static_cast<std::uint8_t>(x);
  p[1] = static_cast<std::uint8_t>(x >> 8);
}

bool later(const CanFrame& a, const CanFrame& b) { return a.timestamp_ns > b.timestamp_ns; }

}  // namespace

std::array<std::uint8_t, kPcapHeaderBytes> pcap_file_header() noexcept {
  std::array<std::uint8_t, kPcapHeaderBytes> h{};
  put_le32(&h[0], 0xA1B2'3C4Du);  // nanosecond-resolution pcap
  put_le16(&h[4], 2);
  put_le16(&h[6], 4);
  put_le32(&h[8], 0);    // thiszone
  put_le32(&h[12], 0);   // sigfigs
  put_le32(&h[16], 16);  // snaplen: one struct can_frame
  put_le32(&h[20], kLinkTypeCanSocketCan);
  return h;
}

std::array<std::uint8_t, kPcapRecordBytes> pcap_record(const CanFrame& f, std::int64_t utc_ns) noexcept {
  std::array<std::uint8_t, kPcapRecordBytes> r{};
  const std::int64_t t = std::max<std::int64_t>(utc_ns, 0);
  put_le32(&r[0], static_cast<std::uint32_t>(t / 1'000'000'000));
  put_le32(&r[4], static_cast<std::uint32_t>(t % 1'000'000'000));
  put_le32(&r[8], 16);
  put_le32(&r[12], 16);
  std::uint32_t id = f.id & (f.extended ? kExtIdMask : kStdIdMask);
  if (f.extended) id |= kCanEffFlag;
  if (f.rtr) id |= kCanRtrFlag;
  for (int i = 0; i < 4; ++i) r[16 + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(id >> (8 * (3 - i)));
  r[20] = std::min<std::uint8_t>(f.dlc, kMaxDlc);  // 21..23 reserved
  for (std::size_t i = 0; i < kMaxDlc; ++i) r[24 + i] = !f.rtr && i < f.dlc ? f.data[i] : std::uint8_t{0};
  return r;
}

std::size_t candump_line(const CanFrame& f, std::int64_t utc_ns, const std::string& iface,
                         std::array<char, kCandumpLineMax>& out) noexcept {
  const std::int64_t t = std::max<std::int64_t>(utc_ns, 0);
  int n = std::snprintf(out.data(), out.size(), "(%lld.%06lld) %.15s ", static_cast<long long>(t / 1'000'000'000),
                        static_cast<long long>((t % 1'000'000'000) / 1000), iface.c_str());
  auto len = static_cast<std::size_t>(std::clamp(n, 0, static_cast<int>(out.size()) - 1));
  n = std::snprintf(out.data() + len, out.size() - len, f.extended ? "%08X#" : "%03X#",
                    f.id & (f.extended ? kExtIdMask : kStdIdMask));
  len += static_cast<std::size_t>(std::max(n, 0));
  if (f.rtr) {
    out[len++] = 'R';
  } else {
    static constexpr char kHex[] = "0123456789ABCDEF";
    for (std::size_t i = 0; i < std::min<std::uint8_t>(f.dlc, kMaxDlc); ++i) {
      out[len++] = kHex[f.data[i] >> 4];
      out[len++] = kHex[f.data[i] & 0xF];
    }
  }
  out[len++] = '\n';
  return len;
}

Result<std::unique_ptr<CanCapture>> CanCapture::open(const std::string& path, CaptureFormat format, std::string iface,
                                                   std::size_t capacity) {
  std::FILE* f = std::fopen(path.c_str(), format == CaptureFormat::pcap ? "wb" : "w");
  if (f == nullptr) return error("CAN capture " + path + ": " + std::strerror(errno));
  if (format == CaptureFormat::pcap) {
    const auto h = pcap_file_header();
    if (std::fwrite(h.data(), 1, h.size(), f) != h.size()) {
      const std::string e = std::strerror(errno);
      std::fclose(f);
      return error("CAN capture " + path + ": " + e);
    }
  }
  if (iface.empty()) iface = "can";
  return std::unique_ptr<CanCapture>(new CanCapture(path, format, std::move(iface), capacity, f));
}

CanCapture::CanCapture(std::string path, CaptureFormat format, std::string iface, std::size_t capacity, std::FILE* f)
    : path_(std::move(path)),
      format_(format),
      iface_(std::move(iface)),
      file_(f),
      utc_minus_mono_ns_(utc_ns() - mono_ns()),
      queue_(capacity) {
  writer_ = std::thread([this] { writer_loop(); });
}

CanCapture::~CanCapture() { (void)close(); }

void CanCapture::record(const CanFrame& f) noexcept {
  CanFrame c = f;
  if (c.timestamp_ns == 0) c.timestamp_ns = mono_ns();
  if (queue_.try_push(c)) recorded_.fetch_add(1, std::memory_order_relaxed);
}

void CanCapture::write_frame(const CanFrame& f) {
  const std::int64_t utc = f.timestamp_ns + utc_minus_mono_ns_;
  bool ok = true;
  if (format_ == CaptureFormat::pcap) {
    const auto r = pcap_record(f, utc);
    ok = std::fwrite(r.data(), 1, r.size(), file_) == r.size();
  } else {
    std::array<char, kCandumpLineMax> line;
    const std::size_t n = candump_line(f, utc, iface_, line);
    ok = std::fwrite(line.data(), 1, n, file_) == n;
  }
  if (!ok) {
    std::lock_guard<std::mutex> g(error_mu_);
    if (error_.empty()) error_ = path_ + ": " + std::strerror(errno);
    return;
  }
  written_.fetch_add(1, std::memory_order_relaxed);
}

void CanCapture::writer_loop() {
  std::vector<CanFrame> heap;  // min-heap by time stamp
  heap.reserve(queue_.capacity() * 2);  // allocated once: the steady state allocates nothing
  for (;;) {
    const bool last = !run_.load(std::memory_order_acquire);
    CanFrame f;
    while (queue_.try_pop(f)) {
      heap.push_back(f);
      std::push_heap(heap.begin(), heap.end(), later);
    }
    // A frame is recorded within the window after its time stamp: older ones are final.
    const std::int64_t settled = mono_ns() - kReorderWindowNs;
    bool wrote = false;
    while (!heap.empty() && (last || heap.front().timestamp_ns < settled)) {
      std::pop_heap(heap.begin(), heap.end(), later);
      write_frame(heap.back());
      heap.pop_back();
      wrote = true;
    }
    if (wrote) std::fflush(file_);
    if (last) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

Status CanCapture::close() {
  if (writer_.joinable()) {
    run_.store(false, std::memory_order_release);
    writer_.join();
  }
  if (file_ != nullptr) {
    if (std::fclose(file_) != 0) {
      std::lock_guard<std::mutex> g(error_mu_);
      if (error_.empty()) error_ = path_ + ": " + std::strerror(errno);
    }
    file_ = nullptr;
  }
  std::lock_guard<std::mutex> g(error_mu_);
  if (!error_.empty()) return error("CAN capture " + error_);
  return {};
}

std::error_code CapturingChannel::send(const CanFrame& frame) noexcept {
  const std::error_code ec = inner_->send(frame);
  if (!ec) {
    CanFrame c = frame;
    c.timestamp_ns = mono_ns();
    capture_.record(c);
  }
  return ec;
}

std::error_code CapturingChannel::receive(CanFrame& out, std::chrono::nanoseconds timeout) noexcept {
  const std::error_code ec = inner_->receive(out, timeout);
  if (!ec) capture_.record(out);
  return ec;
}

}  // namespace rehab::can
