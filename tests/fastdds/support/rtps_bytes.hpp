// Hand-built RTPS datagrams for the Fast DDS tests: a little-endian byte
// writer and the RTPS header, submessage and parameter-list framing.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace rehab::fastdds_test {

// Little-endian RTPS/CDR writer.
struct Bytes {
  std::vector<uint8_t> b;
  Bytes& u8(uint8_t v) {
    b.push_back(v);
    return *this;
  }
  Bytes& u16(uint16_t v) { return u8(static_cast<uint8_t>(v)).u8(static_cast<uint8_t>(v >> 8)); }
  Bytes& u32(uint32_t v) { return u16(static_cast<uint16_t>(v)).u16(static_cast<uint16_t>(v >> 16)); }
  Bytes& raw(const void* p, size_t n) {
    const auto* c = static_cast<const uint8_t*>(p);
    b.insert(b.end(), c, c + n);
    return *this;
  }
  Bytes& raw(const Bytes& o) { return raw(o.b.data(), o.b.size()); }
  Bytes& align4() {
    while (b.size() % 4 != 0) {
      u8(0);
    }
    return *this;
  }
  Bytes& str(const std::string& s) {  // CDR string: length with the NUL, the NUL, padding
    u32(static_cast<uint32_t>(s.size() + 1)).raw(s.data(), s.size()).u8(0);
    return align4();
  }
  Bytes& sn(uint64_t v) { return u32(static_cast<uint32_t>(v >> 32)).u32(static_cast<uint32_t>(v)); }
};

inline Bytes rtps_header(const std::array<uint8_t, 12>& prefix) {
  Bytes m;
  m.raw("RTPS", 4).u8(2).u8(3).u8(0x01).u8(0x0f).raw(prefix.data(), prefix.size());
  return m;
}

// A submessage, little-endian flag set.
inline void submessage(Bytes& m, uint8_t id, uint8_t flags, const Bytes& body) {
  m.u8(id).u8(static_cast<uint8_t>(flags | 0x01)).u16(static_cast<uint16_t>(body.b.size())).raw(body);
}

inline void param(Bytes& pl, uint16_t pid, const Bytes& value) {
  Bytes v = value;
  v.align4();
  pl.u16(pid).u16(static_cast<uint16_t>(v.b.size())).raw(v);
}

// A participant's GUID (entity 0x000001c1) as 16 bytes.
inline Bytes participant_guid(const std::array<uint8_t, 12>& prefix) {
  Bytes g;
  g.raw(prefix.data(), prefix.size()).u8(0).u8(0).u8(1).u8(0xc1);
  return g;
}

// A DATA submessage's body from the SPDP writer to the SPDP reader, up to its
// payload or inline QoS.
inline Bytes spdp_data_body(uint64_t sn) {
  Bytes d;
  d.u16(0).u16(16);
  d.u8(0).u8(0x01).u8(0x00).u8(0xc7);  // SPDP reader
  d.u8(0).u8(0x01).u8(0x00).u8(0xc2);  // SPDP writer
  d.sn(sn);
  return d;
}

// A DATA(p) announcing the participant: lease of lease_s seconds plus
// lease_fraction / 2^32 s, metatraffic and default unicast locator
// 127.0.0.1:locator_port, SPDP and SEDP built-in endpoints.
inline std::vector<uint8_t> spdp_announcement(const std::array<uint8_t, 12>& prefix, uint32_t lease_s,
                                              uint32_t lease_fraction, uint32_t locator_port) {
  Bytes pl;
  pl.u8(0).u8(3).u16(0);                                      // PL_CDR_LE
  param(pl, 0x0050, participant_guid(prefix));                // PID_PARTICIPANT_GUID
  param(pl, 0x0015, Bytes{}.u8(2).u8(3));                     // PID_PROTOCOL_VERSION
  param(pl, 0x0016, Bytes{}.u8(1).u8(15));                    // PID_VENDORID
  param(pl, 0x0002, Bytes{}.u32(lease_s).u32(lease_fraction));  // PID_PARTICIPANT_LEASE_DURATION
  Bytes locator;
  locator.u32(1).u32(locator_port).u32(0).u32(0).u32(0).u8(127).u8(0).u8(0).u8(1);  // UDPv4
  param(pl, 0x0032, locator);                                 // PID_METATRAFFIC_UNICAST_LOCATOR
  param(pl, 0x0031, locator);                                 // PID_DEFAULT_UNICAST_LOCATOR
  param(pl, 0x0058, Bytes{}.u32(0x3f));                       // PID_BUILTIN_ENDPOINT_SET: SPDP, SEDP
  pl.u16(0x0001).u16(0);                                      // PID_SENTINEL
  Bytes m = rtps_header(prefix);
  submessage(m, 0x15, 0x04, spdp_data_body(1).raw(pl));
  return m.b;
}

// Its goodbye: DATA(p) with inline QoS, key hash and status disposed|unregistered.
inline std::vector<uint8_t> spdp_goodbye(const std::array<uint8_t, 12>& prefix) {
  Bytes qos;
  param(qos, 0x0070, participant_guid(prefix));              // PID_KEY_HASH
  param(qos, 0x0071, Bytes{}.u8(0).u8(0).u8(0).u8(3));       // PID_STATUS_INFO
  qos.u16(0x0001).u16(0);
  Bytes m = rtps_header(prefix);
  submessage(m, 0x15, 0x02, spdp_data_body(2).raw(qos));
  return m.b;
}

}  // namespace rehab::fastdds_test
