#pragma once
// Checks of identifiers and free text at the service's boundary: every
// part of the clinic service (clinic/service/core.hpp) refuses bad input
// with the same messages. Pure functions, thread-safe.
#include <cstddef>
#include <string>

#include "idl/contract/ids.hpp"
#include "device/core/result.hpp"

namespace rehab::clinic {

// Identifier rules: 1..max characters of [A-Za-z0-9._-], starting with a
// letter or digit (max: the contract's bounds, idl/contract/ids.hpp). what names
// the field in the message.
Status check_id(const std::string& id, std::size_t max, const std::string& what);
// Free text: at most max bytes of valid UTF-8 without control characters
// (newlines allowed when multiline).
Status check_text(const std::string& s, std::size_t max, const std::string& what, bool multiline = false);

}  // namespace rehab::clinic
