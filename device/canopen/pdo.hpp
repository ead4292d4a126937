#pragma once
// PDO communication and mapping parameters (CiA 301 §7.4.8, objects
// 0x1400/0x1600 for RPDOs, 0x1800/0x1A00 for TPDOs) and their configuration
// on a remote node through SDO writes at configure time.
//
// "RPDO" and "TPDO" are named from the NODE's point of view, as in its
// object dictionary: the master sends a node's RPDOs and receives its TPDOs.
#include <array>
#include <cstdint>
#include <optional>

#include "device/canopen/protocol.hpp"
#include "device/canopen/sdo_script.hpp"
#include "device/core/result.hpp"

namespace rehab::canopen {

class SdoClient;

struct PdoEntry {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::uint8_t bits = 0;  // 8, 16 or 32 (byte-aligned mappings only)
  // The 32-bit mapping value 0xIIIISSLL as written to 0x16xx / 0x1Axx.
  [[nodiscard]] constexpr std::uint32_t encoded() const noexcept {
    return (static_cast<std::uint32_t>(index) << 16) | (static_cast<std::uint32_t>(sub) << 8) | bits;
  }
};

inline constexpr std::uint8_t kPdoSyncEvery = 1;    // transmission type: every SYNC
inline constexpr std::uint8_t kPdoEventDriven = 255;  // transmission type: on change (manufacturer/profile event)

struct PdoConfig {
  std::uint8_t number = 1;  // 1..4
  bool enabled = true;
  std::uint32_t cob_id = 0;  // 0: predefined connection set for this node
  std::uint8_t transmission_type = kPdoSyncEvery;  // 1..240: every n-th SYNC; 255: event driven
  std::array<PdoEntry, 8> entries{};
  std::uint8_t count = 0;

  PdoConfig& map(std::uint16_t index, std::uint8_t sub, std::uint8_t bits) noexcept {
    if (count < entries.size()) entries[count++] = PdoEntry{index, sub, bits};
    return *this;
  }
  [[nodiscard]] std::size_t bytes() const noexcept {
    std::size_t b = 0;
    for (std::uint8_t i = 0; i < count; ++i) b += entries[i].bits / 8u;
    return b;
  }
  // Byte offset of index:sub in the PDO, if mapped.
  [[nodiscard]] std::optional<std::size_t> offset_of(std::uint16_t index, std::uint8_t sub) const noexcept {
    std::size_t off = 0;
    for (std::uint8_t i = 0; i < count; ++i) {
      if (entries[i].index == index && entries[i].sub == sub) return off;
      off += entries[i].bits / 8u;
    }
    return std::nullopt;
  }
};

// Checks a mapping before it goes on the wire (1..4, <= 8 bytes, byte sizes).
[[nodiscard]] Status validate(const PdoConfig& pdo);

enum class PdoDirection : std::uint8_t { rpdo, tpdo };

// COB-ID the PDO uses on `node` (the configured one, or the predefined default).
[[nodiscard]] std::uint32_t pdo_cob_id(PdoDirection dir, const PdoConfig& pdo, NodeId node) noexcept;

// The SDO writes that configure the PDO on the node (CiA 301 procedure):
// invalidate the COB-ID, set the transmission type, clear the mapping
// count, write the entries, set the count, validate the COB-ID. A disabled
// config just invalidates (optional: a node may not have that PDO).
[[nodiscard]] Status append_pdo_config(SdoScript& script, PdoDirection dir, const PdoConfig& pdo, NodeId node);
// Writes them (blocking, set-up).
[[nodiscard]] Status configure_pdo(SdoClient& sdo, PdoDirection dir, const PdoConfig& pdo, NodeId node);

}  // namespace rehab::canopen
