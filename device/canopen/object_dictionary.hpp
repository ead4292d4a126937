#pragma once
// A CANopen object dictionary for slave nodes (the simulated drive): typed
// entries addressed by index:sub, with access rights, PDO mappability and
// optional write hooks that validate a value before it is stored.
//
// Set-up (add_*) allocates. read()/write() are for the SDO server and
// check existence (0x06020000 / 0x06090011), access (0x06010001 /
// 0x06010002) and length (0x06070010 / ...12 / ...13). PDO processing
// uses find() once and then the entry's bytes directly, without lookups.
// Thread-safety: one thread at a time.
#include <cstdint>
#include <cstring>
#include <functional>
#include <map>
#include <span>
#include <string>
#include <system_error>
#include <vector>

#include "device/canopen/sdo_abort.hpp"

namespace rehab::canopen {

enum class Access : std::uint8_t { ro, wo, rw, const_ };

struct OdEntry {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  Access access = Access::rw;
  bool mappable = false;
  bool variable_size = false;  // visible string / domain: any length up to max_size
  std::size_t max_size = 0;
  std::vector<std::uint8_t> value;  // fixed size unless variable_size
  // Validates (and may act on) a write; runs before the value is stored.
  std::function<std::error_code(std::span<const std::uint8_t>)> on_write;

  template <class T>
  [[nodiscard]] T as() const noexcept {
    T v{};
    std::memcpy(&v, value.data(), std::min(sizeof(T), value.size()));
    return v;
  }
};

class ObjectDictionary {
 public:
  template <class T>
  OdEntry& add(std::uint16_t index, std::uint8_t sub, Access access, T initial, bool mappable = false) {
    OdEntry e;
    e.index = index;
    e.sub = sub;
    e.access = access;
    e.mappable = mappable;
    e.max_size = sizeof(T);
    e.value.resize(sizeof(T));
    std::memcpy(e.value.data(), &initial, sizeof(T));
    return insert(std::move(e));
  }
  OdEntry& add_string(std::uint16_t index, std::uint8_t sub, Access access, const std::string& initial,
                      std::size_t max_size);

  [[nodiscard]] OdEntry* find(std::uint16_t index, std::uint8_t sub) noexcept;
  [[nodiscard]] const OdEntry* find(std::uint16_t index, std::uint8_t sub) const noexcept;
  [[nodiscard]] bool has_index(std::uint16_t index) const noexcept;

  // Every entry in index:sub order (tests, tools).
  template <class F>
  void for_each(F&& f) const {
    for (const auto& [k, e] : entries_) f(e);
  }

  // SDO access with CiA 301 abort codes.
  std::error_code read(std::uint16_t index, std::uint8_t sub, std::vector<std::uint8_t>& out) const;
  std::error_code write(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> data);

  // Application access (no access-right checks, no hooks). The entry must exist.
  template <class T>
  [[nodiscard]] T get(std::uint16_t index, std::uint8_t sub = 0) const noexcept {
    const OdEntry* e = find(index, sub);
    return e ? e->as<T>() : T{};
  }
  template <class T>
  void set(std::uint16_t index, std::uint8_t sub, T v) noexcept {
    if (OdEntry* e = find(index, sub); e && e->value.size() >= sizeof(T)) std::memcpy(e->value.data(), &v, sizeof(T));
  }

 private:
  OdEntry& insert(OdEntry e);
  static constexpr std::uint32_t key(std::uint16_t index, std::uint8_t sub) noexcept {
    return (static_cast<std::uint32_t>(index) << 8) | sub;
  }
  std::map<std::uint32_t, OdEntry> entries_;
};

}  // namespace rehab::canopen
