#pragma once
// CiA 306 electronic data sheets (EDS) and device configuration files (DCF):
// the INI text that describes a node's object dictionary. parse_eds() reads
// the sections ([FileInfo], [DeviceInfo], [MandatoryObjects] /
// [OptionalObjects] / [ManufacturerObjects] with their object lists, one
// section per object "[6060]" and per sub-index "[1018sub2]"), the object
// types (VAR, ARRAY, RECORD, DOMAIN, DEFTYPE, DEFSTRUCT), the CiA 301 data
// types, the access types (ro, wo, rw, rwr, rww, const), default values
// (decimal, 0x hex, leading-0 octal, $NODEID-relative), limits, PDO
// mappability, CompactSubObj arrays, and a DCF's ParameterValue. The default
// PDO mappings (0x1600..0x17FF, 0x1A00..0x1BFF) must name mappable objects of
// the mapped length. Every error is one line naming the file and line, e.g.
//   "drive.eds:57: [1018sub4] AccessType 'read' is not ro, wo, rw, rwr, rww or const".
//
// check_script() tells whether a node's configuration (sdo_script.hpp) fits
// its EDS before anything is written: an object the node does not have, a
// read-only one, a wrong size, a value outside the object's limits or a PDO
// mapping of an object that may not be mapped is refused with the index and
// the EDS line.
//
// Set-up only (allocates). The parser never throws on bad input (it is
// fuzzed: tests/device/canopen/fuzz/fuzz_eds_parser.cpp).
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>

#include "device/canopen/protocol.hpp"
#include "device/canopen/sdo_script.hpp"
#include "device/core/result.hpp"

namespace rehab::canopen {

enum class EdsObjectType : std::uint8_t { null_ = 0, domain = 2, deftype = 5, defstruct = 6, var = 7, array = 8, record = 9 };
[[nodiscard]] std::string_view to_string(EdsObjectType t) noexcept;

enum class EdsAccess : std::uint8_t { ro, wo, rw, rwr, rww, const_ };
[[nodiscard]] std::string_view to_string(EdsAccess a) noexcept;
[[nodiscard]] constexpr bool writable(EdsAccess a) noexcept {
  return a == EdsAccess::wo || a == EdsAccess::rw || a == EdsAccess::rwr || a == EdsAccess::rww;
}
[[nodiscard]] constexpr bool readable(EdsAccess a) noexcept { return a != EdsAccess::wo; }

// CiA 301 static data types by index: BOOLEAN 0x0001 ... UNSIGNED64 0x001B.
// Name ("UNSIGNED16"), or empty for an index that is no data type.
[[nodiscard]] std::string_view data_type_name(std::uint16_t type) noexcept;
// Size in bits; 0 for the variable-length ones (strings, domain).
[[nodiscard]] unsigned data_type_bits(std::uint16_t type) noexcept;

// A value of the dictionary: an object of type VAR, or one sub-index of an ARRAY / RECORD.
struct EdsEntry {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::string name;
  std::uint16_t data_type = 0;
  EdsAccess access = EdsAccess::ro;
  bool pdo_mapping = false;
  std::string default_text;                  // as written ("" when absent)
  std::optional<std::int64_t> default_value; // numeric types: the value (without $NODEID)
  bool default_plus_node_id = false;         // "$NODEID+0x180": add the node id
  std::string parameter_value;               // DCF: the configured value ("" when absent)
  std::optional<std::int64_t> low, high;     // LowLimit / HighLimit
  int line = 0;                              // the line of its section header

  // The default for node `node` (numeric types with a default only).
  [[nodiscard]] std::optional<std::int64_t> default_for(NodeId node) const noexcept {
    if (!default_value) return std::nullopt;
    return *default_value + (default_plus_node_id ? node : 0);
  }
};

struct EdsObject {
  std::uint16_t index = 0;
  std::string name;
  EdsObjectType type = EdsObjectType::var;
  std::uint8_t sub_number = 0;  // ARRAY / RECORD: sub-indices present, sub 0 included
  int line = 0;
  std::map<std::uint8_t, EdsEntry> entries;  // VAR: sub 0 only
};

struct Eds {
  std::string source;  // for messages ("rehab-simdrive.eds")
  std::string vendor_name, product_name;
  std::uint32_t vendor_number = 0, product_number = 0;
  bool dcf = false;  // a [DeviceComissioning] section: a device configuration file
  std::map<std::uint16_t, EdsObject> objects;

  [[nodiscard]] const EdsEntry* find(std::uint16_t index, std::uint8_t sub) const noexcept;
  [[nodiscard]] const EdsObject* object(std::uint16_t index) const noexcept;
};

[[nodiscard]] Result<Eds> parse_eds(std::string_view text, std::string_view source = "eds");
[[nodiscard]] Result<Eds> load_eds(const std::string& path);

// Whether node `node` can take every write of `script` (see the top). An
// optional write (invalidating a PDO the node may not have) is fine when the
// object is missing.
[[nodiscard]] Status check_script(const Eds& eds, const SdoScript& script, NodeId node);

}  // namespace rehab::canopen
