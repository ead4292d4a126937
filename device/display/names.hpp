#pragma once
// The display uses the platform's one table of enumeration names (idl/names.hpp).
#include "idl/names.hpp"

namespace rehab::display {
using msg::name;
}  // namespace rehab::display
