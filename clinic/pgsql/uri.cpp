#include "clinic/pgsql/uri.hpp"

#include <cctype>
#include <vector>

namespace rehab::pgsql {

bool is_postgres_uri(std::string_view s) noexcept {
  return s.starts_with("postgresql://") || s.starts_with("postgres://");
}

bool valid_site(std::string_view site) noexcept {
  if (site.empty() || site.size() > 32) return false;
  for (char c : site) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_' && c != '-') return false;
  }
  return true;
}

std::string redact_uri(std::string_view uri) {
  std::string out(uri);
  // user:password@ in the authority part.
  if (const auto scheme = out.find("://"); scheme != std::string::npos) {
    const auto start = scheme + 3;
    const auto end = out.find_first_of("/?", start);
    const auto at = out.rfind('@', end == std::string::npos ? std::string::npos : end);
    if (at != std::string::npos && at >= start) {
      const auto colon = out.find(':', start);
      if (colon != std::string::npos && colon < at) out.replace(colon + 1, at - colon - 1, "***");
    }
  }
  // password=... among the query parameters.
  for (std::size_t p = out.find("password="); p != std::string::npos; p = out.find("password=", p + 1)) {
    if (p > 0 && out[p - 1] != '?' && out[p - 1] != '&') continue;
    const auto v = p + 9;
    const auto e = out.find('&', v);
    out.replace(v, (e == std::string::npos ? out.size() : e) - v, "***");
  }
  return out;
}

Result<Target> parse_target(const std::string& uri) {
  Target t;
  t.shown = redact_uri(uri);
  t.site = kDefaultSite;
  if (!is_postgres_uri(uri)) return error("database " + t.shown + " is not a postgresql:// URI");
  const auto q = uri.find('?');
  if (q == std::string::npos) {
    t.conninfo = uri;
    return t;
  }
  std::vector<std::string> kept;
  std::size_t p = q + 1;
  while (p <= uri.size()) {
    auto e = uri.find('&', p);
    if (e == std::string::npos) e = uri.size();
    const std::string param = uri.substr(p, e - p);
    if (param.starts_with("site=")) {
      t.site = param.substr(5);
      if (!valid_site(t.site))
        return error("database " + t.shown + ": site '" + t.site + "' is not 1..32 characters of [A-Za-z0-9_-]");
    } else if (!param.empty()) {
      kept.push_back(param);
    }
    p = e + 1;
  }
  t.conninfo = uri.substr(0, q);
  for (std::size_t i = 0; i < kept.size(); ++i) t.conninfo += (i == 0 ? "?" : "&") + kept[i];
  return t;
}

}  // namespace rehab::pgsql
