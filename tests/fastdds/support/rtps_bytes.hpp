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

}  // namespace rehab::fastdds_test
