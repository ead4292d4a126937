#pragma once
// Which recorder records which device, when several share one site database.
//
// Rendezvous (highest random weight) hashing of the device id over the ids
// of the live recorders: every recorder computes the same owner from the
// same member list, with no table of assignments to keep; when a recorder
// leaves, only its own devices move (each to the member that ranks next for
// it), and when one joins it takes about 1/N of the devices from the others.
// The hash is FNV-1a 64 with a splitmix64 finaliser: plain integer
// arithmetic, the same on every platform and build (members of different
// builds must agree).
//
// The member list is a hint: two recorders may briefly disagree (one saw a
// change before the other); the store's per-device lock
// (SessionStore::group(), WriterGroup::claim) is what guarantees that only
// one writes a device at a time. Pure functions, thread-safe.
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace rehab::recording {

// The weight of (member, device); stable across processes and builds.
std::uint64_t rendezvous_weight(std::string_view member_id, std::string_view device_id) noexcept;

// The member that records the device: the highest weight (ties: the smaller
// id). "" when there are no members.
std::string rendezvous_owner(std::string_view device_id, const std::vector<std::string>& members);

}  // namespace rehab::recording
