#pragma once
// Fuzz entry points shared by the libFuzzer targets (built with REHAB_FUZZ)
// and the corpus unit test (built always), so the decoders are exercised in
// the normal build too.
//
// Frame input: records of 14 bytes: id (4, little-endian), flags (bit 0
// extended, bit 1 RTR), dlc (raw, may exceed 8), 8 data bytes.
// SDO input: records of 8 bytes, each one SDO response payload.
// EDS input: the text of a CiA 306 EDS / DCF.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <deque>
#include <vector>

#include "device/canopen/can_channel.hpp"
#include "device/canopen/eds.hpp"
#include "device/canopen/frame_decoder.hpp"
#include "device/canopen/master.hpp"
#include "device/canopen/object_dictionary.hpp"
#include "device/canopen/sdo_client.hpp"
#include "device/canopen/sdo_protocol.hpp"
#include "device/canopen/sdo_server.hpp"

namespace rehab::canopen::fuzz {

// A channel that hands out scripted frames and swallows what is sent.
class ScriptChannel final : public can::CanChannel {
 public:
  std::deque<can::CanFrame> rx;
  std::error_code send(const can::CanFrame& f) noexcept override { return f.valid() ? std::error_code{} : can::CanError::invalid_frame; }
  std::error_code receive(can::CanFrame& out, std::chrono::nanoseconds) noexcept override {
    if (rx.empty()) return can::CanError::timeout;
    out = rx.front();
    rx.pop_front();
    return {};
  }
  std::error_code set_filters(std::span<const can::CanFilter>) override { return {}; }
  can::BusState bus_state() const noexcept override { return can::BusState::error_active; }
  can::CanCounters counters() const noexcept override { return {}; }
};

inline can::CanFrame frame_from(const std::uint8_t* p) {
  can::CanFrame f;
  std::uint32_t id = 0;
  std::memcpy(&id, p, 4);
  f.extended = (p[4] & 1) != 0;
  f.rtr = (p[4] & 2) != 0;
  f.id = id & (f.extended ? can::kExtIdMask : 0x7FFu);
  f.dlc = p[5];
  std::memcpy(f.data.data(), p + 6, 8);
  return f;
}

inline NodeConfig fuzz_node(NodeId id) {
  NodeConfig n;
  n.id = id;
  PdoConfig t1;
  t1.number = 1;
  t1.map(0x6041, 0, 16).map(0x6064, 0, 32).map(0x6077, 0, 16);
  PdoConfig t2;
  t2.number = 2;
  t2.map(0x606C, 0, 32).map(0x6061, 0, 8);
  PdoConfig r1;
  r1.number = 1;
  r1.map(0x6040, 0, 16).map(0x60C1, 1, 32);
  n.tpdos = {t1, t2};
  n.rpdos = {r1};
  return n;
}

// Decoder, SDO parsers and the master's dispatch over arbitrary frames.
inline void fuzz_frames(const std::uint8_t* data, std::size_t size) {
  ScriptChannel ch;
  Master m(ch);
  for (NodeId id = 1; id <= 3; ++id) (void)m.add_node(fuzz_node(id));
  std::uint8_t buf[16];
  (void)m.sdo(1).start_upload(0x1008, 0, buf, 0);
  std::int64_t now = 0;
  for (std::size_t off = 0; off + 14 <= size; off += 14) {
    const can::CanFrame f = frame_from(data + off);
    if (auto msg = decode(f)) {
      if (msg->kind == MessageKind::sdo_response) (void)parse_sdo_response(msg->payload);
      if (msg->kind == MessageKind::sdo_request) (void)parse_sdo_request(msg->payload);
    } else {
      (void)to_string(msg.error());
    }
    ch.rx.push_back(f);
    now += 1'000'000;
    m.read(now);
    m.write(now);
    MasterEvent e;
    while (m.poll_event(e)) (void)e;
  }
}

// SDO response parser and the client state machine (upload and download),
// plus the server over a small dictionary with the request parser.
inline void fuzz_sdo(const std::uint8_t* data, std::size_t size) {
  for (std::size_t off = 0; off + 8 <= size; off += 8) {
    (void)parse_sdo_response(std::span<const std::uint8_t>(data + off, 8));
    (void)parse_sdo_request(std::span<const std::uint8_t>(data + off, 8));
  }
  ScriptChannel ch;
  SdoClient up(ch, 1), down(ch, 1);
  std::uint8_t dest[32];
  const std::uint8_t src[11] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11};
  (void)up.start_upload(0x2000, 0, dest, 0);
  (void)down.start_download(0x2000, 0, src, 0);
  ObjectDictionary od;
  od.add<std::uint16_t>(0x6040, 0, Access::rw, 0);
  od.add<std::uint32_t>(0x1000, 0, Access::const_, 0x20192);
  od.add_string(0x2000, 0, Access::rw, "seed value", 24);
  SdoServer server(od);
  std::int64_t now = 0;
  for (std::size_t off = 0; off + 8 <= size; off += 8) {
    const auto f = can::CanFrame::make(0x581, std::span<const std::uint8_t>(data + off, 8));
    now += 1'000'000;
    if (!up.busy()) (void)up.start_upload(0x2000, 0, dest, now);
    (void)up.on_frame(f, now);
    if (!down.busy()) (void)down.start_download(0x2000, 0, src, now);
    (void)down.on_frame(f, now);
    (void)server.on_request(std::span<const std::uint8_t>(data + off, 8), now);
    up.poll(now);
    (void)server.poll(now);
  }
}

// The EDS parser on any text; an accepted EDS is then queried and checked
// against a node configuration (CiA 402 parameters and a PDO mapping).
inline void fuzz_eds(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto eds = parse_eds(text, "fuzz.eds");
  if (!eds) return;
  std::size_t n = 0;
  for (const auto& [index, o] : eds->objects) {
    for (const auto& [sub, e] : o.entries) {
      n += e.name.size() + (e.default_for(5) ? 1u : 0u);
      (void)data_type_name(e.data_type);
    }
  }
  SdoScript script = {
      {0x6060, 0, 1, 7, false, "mode"},           {0x60C2, 1, 1, 1, false, "ip period"},
      {0x605A, 0, 2, 6, false, "quick stop"},     {0x1017, 0, 2, 20, false, "heartbeat"},
      {0x1600, 0, 1, 0, false, "rpdo1 count"},    {0x1600, 1, 4, 0x60400010, false, "rpdo1 entry"},
      {0x1A00, 1, 4, 0x60640020, false, "tpdo1"}, {0x1403, 1, 4, 0x80000505, true, "rpdo4 off"},
  };
  (void)check_script(*eds, script, 5);
  (void)n;
}

}  // namespace rehab::canopen::fuzz
