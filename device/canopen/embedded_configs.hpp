#pragma once
// The example bus configurations of deploy/canopen/ and the EDS they name, compiled into the
// library (generated at configure time from the files themselves), so the
// canopen backend has defaults when no configuration file is given.
#include <string_view>

namespace rehab::canopen {

// TOML text of deploy/canopen/<robot>.toml ("ulrr", "spindle"); empty if unknown.
[[nodiscard]] std::string_view embedded_bus_config(std::string_view robot) noexcept;
// Text of the EDS deploy/canopen/<file_name> the built-in configurations name
// ("rehab-simdrive.eds"); empty if unknown.
[[nodiscard]] std::string_view embedded_eds(std::string_view file_name) noexcept;

}  // namespace rehab::canopen
