#pragma once
// Ids and the bounds of the strings the platform exchanges: the bounds of
// idl/common.idl (DeviceId string<32>, EntityId string<64>, Reason
// string<256>) as C++ constants, so that every check of an id's length (the
// device's --id, the clinic's device registration, the recorder's fixed-size
// keys, the store schemas) uses the same number (idl/contract_check.cpp holds
// them to the generated types), and the identity of a recorded session.
// Plain values; thread-safe to copy.
#include <compare>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace rehab::contract {

// Characters of a device id (msg::DeviceId; it also names the DDS partition
// device/<id>).
inline constexpr std::size_t kDeviceIdMaxLength = 32;
// Characters of a patient, therapist, session or prescription id (msg::EntityId).
inline constexpr std::size_t kEntityIdMaxLength = 64;
// Characters of a one-line reason (msg::Reason: a refusal, a revocation).
inline constexpr std::size_t kReasonMaxLength = 256;
// Blocks of one exercise plan (msg::Prescription::blocks).
inline constexpr std::size_t kMaxPlanBlocks = 32;

// 1..max characters (what a bounded IDL string of an id admits, and not empty).
constexpr bool id_length_ok(std::string_view id, std::size_t max_length) noexcept {
  return !id.empty() && id.size() <= max_length;
}

// Which session a record belongs to: session ids are unique per device, not
// necessarily across devices, so the device id is part of the identity.
struct SessionIdentity {
  std::string device_id;
  std::string session_id;
  friend bool operator==(const SessionIdentity&, const SessionIdentity&) = default;
  friend auto operator<=>(const SessionIdentity&, const SessionIdentity&) = default;
};

}  // namespace rehab::contract
