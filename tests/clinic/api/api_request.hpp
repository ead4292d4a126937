#pragma once
// One request to ApiRouter::handle as a test writes it: "GET",
// "/api/sessions?patient=P-1&limit=2", an optional JSON body and bearer
// token. The query is split at '&' and '='; values are taken as written
// (the tests do not percent-encode). Header-only.
#include <string>

#include <nlohmann/json.hpp>

#include "clinic/api/api.hpp"

namespace rehab::clinic::testing {

inline HttpRequest api_request(const std::string& method, const std::string& path,
                               const nlohmann::json& body = nullptr, const std::string& token = "") {
  HttpRequest r;
  r.method = method;
  const auto q = path.find('?');
  r.path = path.substr(0, q);
  if (q != std::string::npos) {
    std::string rest = path.substr(q + 1);
    while (!rest.empty()) {
      const auto amp = rest.find('&');
      const std::string kv = rest.substr(0, amp);
      const auto eq = kv.find('=');
      r.query.emplace(kv.substr(0, eq), eq == std::string::npos ? "" : kv.substr(eq + 1));
      rest = amp == std::string::npos ? "" : rest.substr(amp + 1);
    }
  }
  if (!body.is_null()) {
    r.body = body.dump();
    r.content_type = "application/json";
  }
  if (!token.empty()) r.authorization = "Bearer " + token;
  return r;
}

}  // namespace rehab::clinic::testing
