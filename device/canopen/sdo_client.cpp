#include "device/canopen/sdo_client.hpp"

#include <algorithm>
#include <bit>
#include <cstdio>

#include "device/canopen/sdo_protocol.hpp"
#include "device/core/clock.hpp"

namespace rehab::canopen {

static_assert(std::endian::native == std::endian::little, "typed SDO access assumes a little-endian host");

SdoClient::SdoClient(can::CanChannel& channel, NodeId server, std::chrono::nanoseconds timeout)
    : ch_(channel), server_(server), timeout_ns_(timeout.count()) {}

std::error_code SdoClient::send(const std::array<std::uint8_t, 8>& bytes) noexcept {
  const auto f = can::CanFrame::make(cob::sdo_rx + server_, std::span<const std::uint8_t>(bytes));
  return ch_.send(f);
}

void SdoClient::finish(std::error_code ec) noexcept {
  state_ = State::idle;
  result_ = ec;
}

void SdoClient::fail_and_abort(SdoAbort code) noexcept {
  (void)send(sdo_abort(index_, sub_, static_cast<std::uint32_t>(code)));
  finish(code);
}

bool SdoClient::abort_with(SdoAbort code) noexcept {
  fail_and_abort(code);
  return true;
}

void SdoClient::abort(SdoAbort code) noexcept {
  if (busy()) fail_and_abort(code);
}

std::error_code SdoClient::start_upload(std::uint16_t index, std::uint8_t sub, std::span<std::uint8_t> dest,
                                        std::int64_t now_ns) noexcept {
  if (busy()) return SdoAbort::no_resource;
  index_ = index;
  sub_ = sub;
  dest_ = dest;
  done_ = 0;
  expected_ = 0;
  size_known_ = false;
  toggle_ = false;
  result_ = {};
  if (auto ec = send(sdo_upload_init(index, sub))) {
    result_ = ec;
    return ec;
  }
  state_ = State::upload_init;
  deadline_ = now_ns + timeout_ns_;
  return {};
}

std::error_code SdoClient::start_download(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> src,
                                          std::int64_t now_ns) noexcept {
  if (busy()) return SdoAbort::no_resource;
  if (src.empty()) return SdoAbort::length_too_low;
  index_ = index;
  sub_ = sub;
  src_ = src;
  done_ = 0;
  toggle_ = false;
  result_ = {};
  const auto req = src.size() <= 4 ? sdo_download_expedited(index, sub, src)
                                   : sdo_download_init(index, sub, static_cast<std::uint32_t>(src.size()));
  if (auto ec = send(req)) {
    result_ = ec;
    return ec;
  }
  state_ = State::download_init;
  deadline_ = now_ns + timeout_ns_;
  return {};
}

void SdoClient::send_next_download_segment() noexcept {
  const std::size_t left = src_.size() - done_;
  last_chunk_ = std::min<std::size_t>(left, 7);
  const bool last = last_chunk_ == left;
  if (auto ec = send(sdo_download_segment(toggle_, src_.subspan(done_, last_chunk_), last))) finish(ec);
}

bool SdoClient::on_frame(const can::CanFrame& f, std::int64_t now_ns) noexcept {
  if (f.extended || f.rtr || f.id != cob::sdo_tx + server_) return false;
  if (!busy()) return true;  // late or unsolicited response: ignore
  const auto parsed = parse_sdo_response(f.payload());
  if (!parsed) return abort_with(SdoAbort::bad_command);
  const SdoResponse& r = *parsed;
  using T = SdoResponse::Type;
  if (r.type == T::abort) {
    finish(sdo_error(r.abort_code));
    return true;
  }
  deadline_ = now_ns + timeout_ns_;
  switch (state_) {
    case State::upload_init: {
      if (r.type != T::upload_init) return abort_with(SdoAbort::bad_command);
      if (r.index != index_ || r.subindex != sub_) return abort_with(SdoAbort::general);
      if (r.expedited) {
        if (r.data_len > dest_.size()) return abort_with(SdoAbort::length_too_high);
        std::copy_n(r.data.begin(), r.data_len, dest_.begin());
        done_ = r.data_len;
        finish({});
        return true;
      }
      size_known_ = r.size_indicated;
      expected_ = r.size;
      if (size_known_ && expected_ > dest_.size()) return abort_with(SdoAbort::length_too_high);
      toggle_ = false;
      state_ = State::upload_segment;
      if (auto ec = send(sdo_upload_segment(toggle_))) finish(ec);
      return true;
    }
    case State::upload_segment: {
      if (r.type != T::upload_segment) return abort_with(SdoAbort::bad_command);
      if (r.toggle != toggle_) return abort_with(SdoAbort::toggle_bit);
      if (done_ + r.data_len > dest_.size() || (size_known_ && done_ + r.data_len > expected_)) {
        return abort_with(SdoAbort::length_too_high);
      }
      std::copy_n(r.data.begin(), r.data_len, dest_.begin() + static_cast<std::ptrdiff_t>(done_));
      done_ += r.data_len;
      if (r.last) {
        if (size_known_ && done_ != expected_) return abort_with(SdoAbort::length_mismatch);
        finish({});
        return true;
      }
      toggle_ = !toggle_;
      if (auto ec = send(sdo_upload_segment(toggle_))) finish(ec);
      return true;
    }
    case State::download_init: {
      if (r.type != T::download_init) return abort_with(SdoAbort::bad_command);
      if (r.index != index_ || r.subindex != sub_) return abort_with(SdoAbort::general);
      if (src_.size() <= 4) {
        done_ = src_.size();
        finish({});
        return true;
      }
      toggle_ = false;
      state_ = State::download_segment;
      send_next_download_segment();
      return true;
    }
    case State::download_segment: {
      if (r.type != T::download_segment) return abort_with(SdoAbort::bad_command);
      if (r.toggle != toggle_) return abort_with(SdoAbort::toggle_bit);
      done_ += last_chunk_;
      if (done_ >= src_.size()) {
        finish({});
        return true;
      }
      toggle_ = !toggle_;
      send_next_download_segment();
      return true;
    }
    case State::idle: break;
  }
  return true;
}

void SdoClient::poll(std::int64_t now_ns) noexcept {
  if (busy() && now_ns >= deadline_) fail_and_abort(SdoAbort::timeout);
}

std::int64_t SdoClient::now() const noexcept { return clock_ ? clock_() : mono_ns(); }

std::error_code SdoClient::run_blocking() {
  using namespace std::chrono;
  const nanoseconds wait = idle_wait_ns_ > 0 ? nanoseconds(idle_wait_ns_)
                           : idle_ ? nanoseconds(microseconds(50))
                                   : nanoseconds(milliseconds(1));
  while (busy()) {
    if (idle_) idle_();
    can::CanFrame f;
    if (!ch_.receive(f, wait)) {
      if (!on_frame(f, now()) && sink_) sink_(f);
    }
    poll(now());
  }
  return result_;
}

std::string SdoClient::describe(const char* what, std::uint16_t index, std::uint8_t sub) const {
  char buf[64];
  std::snprintf(buf, sizeof buf, "SDO %s 0x%04X:%02X node %u", what, index, sub, static_cast<unsigned>(server_));
  return buf;
}

Result<std::vector<std::uint8_t>> SdoClient::upload(std::uint16_t index, std::uint8_t sub, std::size_t max_size) {
  std::vector<std::uint8_t> buf(max_size);
  std::error_code ec = start_upload(index, sub, buf, now());
  if (!ec) ec = run_blocking();
  if (ec) return error(ec, describe("upload", index, sub) + ": " + ec.message());
  buf.resize(done_);
  return buf;
}

Status SdoClient::download(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> data) {
  std::error_code ec = start_download(index, sub, data, now());
  if (!ec) ec = run_blocking();
  if (ec) return error(ec, describe("download", index, sub) + ": " + ec.message());
  return {};
}

}  // namespace rehab::canopen
