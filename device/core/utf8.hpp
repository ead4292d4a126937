#pragma once
// UTF-8, the one home of its rules: validation (what every parser and
// protocol check asks: no overlong forms, surrogates, code points beyond
// U+10FFFF or cut sequences) and sanitising (text that may hold any bytes
// made safe to print, log or put into JSON).
//
// Sanitising replaces each maximal ill-formed subpart (the longest prefix
// of a sequence that could still have become a character, or else one
// byte: Unicode's "U+FFFD substitution of maximal subparts", which is also
// what nlohmann::json's error_handler_t::replace does) by the caller's
// replacement: "?" in error messages and logs (doc::utf8_safe), U+FFFD in
// JSON responses (http::json_text).
//
// Thread safety: free functions on values. Allocation: sanitize() only.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace rehab::utf8 {

inline constexpr std::size_t npos = static_cast<std::size_t>(-1);
inline constexpr std::string_view kReplacementCharacter = "\xEF\xBF\xBD";  // U+FFFD

// Length of the well-formed character at s[i] (1 to 4), or 0 when the bytes
// from i do not form one; then *subpart (when given) receives the length of
// the maximal ill-formed subpart there (at least 1).
inline std::size_t char_length(std::string_view s, std::size_t i, std::size_t* subpart = nullptr) {
  const auto c = static_cast<unsigned char>(s[i]);
  if (c < 0x80) return 1;
  std::size_t n = 0;     // continuation bytes
  unsigned lo = 0x80;    // allowed range of the second byte (Unicode table 3-7)
  unsigned hi = 0xBF;
  if (c >= 0xC2 && c <= 0xDF) {
    n = 1;
  } else if (c >= 0xE0 && c <= 0xEF) {
    n = 2;
    if (c == 0xE0) lo = 0xA0;  // no overlong forms
    if (c == 0xED) hi = 0x9F;  // no surrogates
  } else if (c >= 0xF0 && c <= 0xF4) {
    n = 3;
    if (c == 0xF0) lo = 0x90;  // no overlong forms
    if (c == 0xF4) hi = 0x8F;  // nothing beyond U+10FFFF
  } else {
    if (subpart != nullptr) *subpart = 1;  // C0, C1, F5..FF, a lone continuation byte
    return 0;
  }
  for (std::size_t k = 1; k <= n; ++k) {
    if (i + k >= s.size()) {
      if (subpart != nullptr) *subpart = k;  // cut at the end
      return 0;
    }
    const auto cc = static_cast<unsigned char>(s[i + k]);
    const unsigned low = k == 1 ? lo : 0x80U, high = k == 1 ? hi : 0xBFU;
    if (cc < low || cc > high) {
      if (subpart != nullptr) *subpart = k;
      return 0;
    }
  }
  return n + 1;
}

// Offset of the first byte that is not part of a well-formed character, or npos.
inline std::size_t first_invalid(std::string_view s) {
  std::size_t i = 0;
  while (i < s.size()) {
    const std::size_t n = char_length(s, i);
    if (n == 0) return i;
    i += n;
  }
  return npos;
}

inline bool valid(std::string_view s) { return first_invalid(s) == npos; }

// s with every maximal ill-formed subpart replaced by `replacement`.
inline std::string sanitize(std::string_view s, std::string_view replacement) {
  std::string out;
  out.reserve(s.size());
  std::size_t i = 0;
  while (i < s.size()) {
    std::size_t bad = 1;
    const std::size_t n = char_length(s, i, &bad);
    if (n != 0) {
      out.append(s.substr(i, n));
      i += n;
    } else {
      out.append(replacement);
      i += bad;
    }
  }
  return out;
}

}  // namespace rehab::utf8
