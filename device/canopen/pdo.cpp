#include "device/canopen/pdo.hpp"

#include <string>

#include "device/canopen/sdo_client.hpp"

namespace rehab::canopen {

Status validate(const PdoConfig& pdo) {
  const std::string name = "PDO " + std::to_string(pdo.number);
  if (pdo.number < 1 || pdo.number > 4) return error(name + ": number must be 1..4");
  if (pdo.transmission_type == 0 || (pdo.transmission_type > 240 && pdo.transmission_type < 254)) {
    return error(name + ": transmission type must be 1..240, 254 or 255");
  }
  for (std::uint8_t i = 0; i < pdo.count; ++i) {
    const auto b = pdo.entries[i].bits;
    if (b != 8 && b != 16 && b != 32) return error(name + ": entry " + std::to_string(i + 1) + " must be 8, 16 or 32 bits");
  }
  if (pdo.bytes() > 8) return error(name + ": mapped objects exceed 8 bytes");
  return {};
}

std::uint32_t pdo_cob_id(PdoDirection dir, const PdoConfig& pdo, NodeId node) noexcept {
  if (pdo.cob_id != 0) return pdo.cob_id & 0x7FFu;
  return dir == PdoDirection::rpdo ? cob::rpdo(pdo.number, node) : cob::tpdo(pdo.number, node);
}

Status append_pdo_config(SdoScript& script, PdoDirection dir, const PdoConfig& pdo, NodeId node) {
  if (auto ok = validate(pdo); !ok) return ok;
  const bool r = dir == PdoDirection::rpdo;
  const auto n = static_cast<std::uint16_t>(pdo.number - 1);
  const std::uint16_t comm = static_cast<std::uint16_t>((r ? od::rpdo_comm : od::tpdo_comm) + n);
  const std::uint16_t map = static_cast<std::uint16_t>((r ? od::rpdo_map : od::tpdo_map) + n);
  const std::uint32_t cob = pdo_cob_id(dir, pdo, node);
  const char* comm_what = r ? "RPDO communication" : "TPDO communication";
  const char* map_what = r ? "RPDO mapping" : "TPDO mapping";
  script.push_back({comm, 1, 4, cob | cob::pdo_invalid, !pdo.enabled, comm_what});
  if (!pdo.enabled) return {};
  script.push_back({comm, 2, 1, pdo.transmission_type, false, comm_what});
  script.push_back({map, 0, 1, 0, false, map_what});
  for (std::uint8_t i = 0; i < pdo.count; ++i) {
    script.push_back({map, static_cast<std::uint8_t>(i + 1), 4, pdo.entries[i].encoded(), false, map_what});
  }
  script.push_back({map, 0, 1, pdo.count, false, map_what});
  script.push_back({comm, 1, 4, cob, false, comm_what});
  return {};
}

Status configure_pdo(SdoClient& sdo, PdoDirection dir, const PdoConfig& pdo, NodeId node) {
  SdoScript s;
  if (auto ok = append_pdo_config(s, dir, pdo, node); !ok) return ok;
  return run_script(sdo, s);
}

}  // namespace rehab::canopen
