#include "clinic/service/checks.hpp"

#include <algorithm>

#include "clinic/prescription/errors.hpp"
#include "device/core/utf8.hpp"

namespace rehab::clinic {

namespace rx = rehab::prescription;
using rx::Errc;


Status check_id(const std::string& id, std::size_t max, const std::string& what) {
  if (id.empty()) return rx::fail(Errc::kInvalid, what + " is required");
  if (id.size() > max)
    return rx::fail(Errc::kInvalid, what + " '" + id.substr(0, max) + "...' is longer than " + std::to_string(max) +
                                        " characters");
  auto ok_char = [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' ||
           c == '-';
  };
  const bool first_ok = (id[0] >= 'a' && id[0] <= 'z') || (id[0] >= 'A' && id[0] <= 'Z') || (id[0] >= '0' && id[0] <= '9');
  if (!first_ok || !std::all_of(id.begin(), id.end(), ok_char))
    return rx::fail(Errc::kInvalid, what + " '" + id +
                                        "' may only hold letters, digits, '.', '_' and '-' and must start with a "
                                        "letter or digit");
  return {};
}

Status check_text(const std::string& s, std::size_t max, const std::string& what, bool multiline) {
  if (s.size() > max)
    return rx::fail(Errc::kInvalid, what + " is " + std::to_string(s.size()) + " bytes long (at most " +
                                        std::to_string(max) + ")");
  if (!utf8::valid(s)) return rx::fail(Errc::kInvalid, what + " is not valid UTF-8");
  for (char c : s) {
    const auto u = static_cast<unsigned char>(c);
    if ((u < 0x20 && !(multiline && (c == '\n' || c == '\t'))) || u == 0x7F)
      return rx::fail(Errc::kInvalid, what + " contains a control character");
  }
  return {};
}

}  // namespace rehab::clinic
