#pragma once
// CANopen bus configuration from TOML (deploy/canopen/*.toml): the CAN
// interface, SYNC period, timeouts and one [[drive]] table per joint.
// Users write degrees / millimetres (keys say so: _deg, _mm, _deg_s);
// the result is SI (rad, m). Every error names the file, the table and the
// key, e.g. "ulrr.toml: drive[2] 'lift': gear_ratio must be > 0". A drive's
// eds = "file.eds" names its EDS (CiA 306, eds.hpp): the TOML stays the
// compact form, and the axis's configuration is checked against the EDS.
// Set-up only (allocates, reads files).
#include <chrono>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "device/canopen/drive_config.hpp"
#include "device/core/result.hpp"

namespace rehab::canopen {

struct BusConfig {
  std::string robot;                 // "ulrr", "spindle" (informational)
  std::string interface = "virtual"; // SocketCAN interface (can0, vcan0) or "virtual"
  std::uint32_t bitrate = 1'000'000; // bit/s of the bus (set on the interface; used for the load check)
  std::chrono::microseconds sync_period{1000};
  std::chrono::milliseconds sdo_timeout{100};
  std::chrono::milliseconds boot_timeout{3000};
  NodeId master_node_id = 127;                    // the master's own heartbeat COB-ID 0x700 + id
  std::chrono::milliseconds master_heartbeat{20}; // its period (drives consume it, 0x1016)
  std::vector<DriveConfig> drives;
};

// `base_dir`: where the drives' eds files are (load_bus_config: the file's
// directory); "" looks them up among the built-in ones (embedded_configs.hpp).
[[nodiscard]] Result<BusConfig> parse_bus_config(std::string_view toml_text, std::string_view source = "config",
                                                 std::string_view base_dir = "");
[[nodiscard]] Result<BusConfig> load_bus_config(const std::string& path);

// Nominal bus load (0..1, without bit stuffing) of the cyclic traffic the
// CiA 402 axes generate: SYNC + RPDO1 + TPDO1 every period, TPDO2 every n-th.
[[nodiscard]] double estimated_bus_load(const BusConfig& cfg) noexcept;

// Every drive in cyclic synchronous torque (the backend's torque_drives,
// rehab-device --can-torque). A CST drive's velocity actual (TPDO2) is the
// controller's damping feedback, so it comes at least every 2nd SYNC
// (kMaxCstTpdo2EveryNSync): with every 4th, one run in about 14 of the
// SPINDLE's admittance block ran away into a speed_limit fault (a velocity up
// to 5 ms old in the D term), none in 100 with every 2nd. At 1 ms with 3
// drives that is 75 % of 1 Mbit/s (CST's RPDO1 is the shortest).
inline constexpr std::uint8_t kMaxCstTpdo2EveryNSync = 2;
void use_torque_drives(BusConfig& cfg) noexcept;

}  // namespace rehab::canopen
