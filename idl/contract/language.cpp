#include "idl/contract/language.hpp"

#include <vector>

namespace rehab::contract {

namespace {

bool alpha(char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z'); }
bool digit(char c) { return c >= '0' && c <= '9'; }
bool all_of(std::string_view s, bool (*f)(char)) {
  for (char c : s)
    if (!f(c)) return false;
  return true;
}
bool alnum(char c) { return alpha(c) || digit(c); }

std::vector<std::string_view> subtags(std::string_view tag) {
  std::vector<std::string_view> out;
  std::size_t start = 0;
  for (std::size_t i = 0; i <= tag.size(); ++i) {
    if (i == tag.size() || tag[i] == '-') {
      out.push_back(tag.substr(start, i - start));
      start = i + 1;
    }
  }
  return out;
}

char lower(char c) { return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c; }
char upper(char c) { return (c >= 'a' && c <= 'z') ? static_cast<char>(c - 'a' + 'A') : c; }

}  // namespace

std::optional<std::string> language_tag_problem(std::string_view tag) {
  const std::string quoted = "\"" + std::string(tag.substr(0, kLanguageTagMaxLength + 1)) + "\"";
  if (tag.empty()) return std::string("the language tag is empty");
  if (tag.size() > kLanguageTagMaxLength)
    return "the language tag " + quoted + "... has more than " + std::to_string(kLanguageTagMaxLength) +
           " characters";
  const auto parts = subtags(tag);
  for (auto p : parts)
    if (p.empty() || !all_of(p, alnum))
      return "the language tag " + quoted + " is not letters and digits separated by single hyphens";
  const auto& lang = parts[0];
  if (lang.size() < 2 || lang.size() > 3 || !all_of(lang, alpha))
    return "the language tag " + quoted + " does not start with a 2- or 3-letter language (e.g. \"ar\", \"zh-Hans\")";
  std::size_t i = 1;
  if (i < parts.size() && parts[i].size() == 4 && all_of(parts[i], alpha)) ++i;  // script
  if (i < parts.size() && ((parts[i].size() == 2 && all_of(parts[i], alpha)) ||
                           (parts[i].size() == 3 && all_of(parts[i], digit))))
    ++i;  // region
  for (; i < parts.size(); ++i) {
    const auto& v = parts[i];
    const bool variant = (v.size() >= 5 && v.size() <= 8) || (v.size() == 4 && digit(v[0]));
    if (!variant)
      return "the language tag " + quoted + " has a subtag \"" + std::string(v) +
             "\" that is not a script, region or variant (extensions and private use are not supported)";
  }
  return std::nullopt;
}

std::string canonical_language_tag(std::string_view tag) {
  std::string out;
  const auto parts = subtags(tag);
  for (std::size_t i = 0; i < parts.size(); ++i) {
    std::string p(parts[i]);
    for (auto& c : p) c = lower(c);
    if (i > 0 && p.size() == 4 && all_of(p, alpha)) p[0] = upper(p[0]);
    else if (i > 0 && p.size() == 2 && all_of(p, alpha)) for (auto& c : p) c = upper(c);
    if (i > 0) out += '-';
    out += p;
  }
  return out;
}

}  // namespace rehab::contract
