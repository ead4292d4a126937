#pragma once
// A node's configuration as data: the SDO downloads that configure it, in
// order (CiA 402 parameters, heartbeats, the CiA 301 PDO procedure). Built
// at set-up; run blocking at bring-up (run_script) or, on the cycle path,
// one download per cycle by an SdoScriptRunner (re-configuring a rebooted
// node without blocking the control loop). The same list is what an EDS
// check (eds.hpp) inspects before anything is written.
#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <system_error>
#include <vector>

#include "device/core/result.hpp"

namespace rehab::canopen {

class SdoClient;

struct SdoWrite {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::uint8_t size = 4;      // 1, 2 or 4 bytes (expedited)
  std::uint32_t value = 0;    // little-endian on the wire
  // A node without this object (abort 0x06020000) is accepted: invalidating
  // a PDO the node does not have.
  bool optional = false;
  const char* what = "";      // static text for errors, e.g. "RPDO 1 mapping"

  [[nodiscard]] std::array<std::uint8_t, 4> bytes() const noexcept {
    return {static_cast<std::uint8_t>(value), static_cast<std::uint8_t>(value >> 8),
            static_cast<std::uint8_t>(value >> 16), static_cast<std::uint8_t>(value >> 24)};
  }
};
using SdoScript = std::vector<SdoWrite>;

// "0x1600:01 (RPDO 1 mapping)" for error texts (allocates).
[[nodiscard]] std::string describe(const SdoWrite& w);

// Runs every write with the blocking helpers (set-up). The error names the
// write, e.g. "0x6060:00 (mode of operation): SDO abort 0x06090030 ...".
[[nodiscard]] Status run_script(SdoClient& sdo, const SdoScript& script);

// Runs a script on the cycle path: call step() once per cycle after
// Master::read() (which hands SDO responses to the client). No allocation.
class SdoScriptRunner {
 public:
  void start(const SdoScript& script) noexcept;
  void cancel() noexcept;
  // Starts the next write when the previous one ended; true while running.
  bool step(SdoClient& sdo, std::int64_t now_ns) noexcept;
  [[nodiscard]] bool running() const noexcept { return script_ != nullptr; }
  // The last run: ok (empty), or the abort / timeout of write failed_at().
  [[nodiscard]] std::error_code result() const noexcept { return result_; }
  [[nodiscard]] std::size_t failed_at() const noexcept { return failed_at_; }

 private:
  const SdoScript* script_ = nullptr;
  std::size_t next_ = 0;
  bool in_flight_ = false;
  std::array<std::uint8_t, 4> buf_{};
  std::error_code result_;
  std::size_t failed_at_ = 0;
};

}  // namespace rehab::canopen
