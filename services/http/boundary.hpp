#pragma once
// Helpers for the HTTP boundary of the services (rehab-clinic's API and
// page, rehab-display's page and API): text that any request may put into a
// response, independent of the HTTP library.
//
// Thread safety: free functions without state.
#include <string>

#include <nlohmann/json.hpp>

namespace rehab::http {

// The JSON text of `j`, never throwing on bytes that are not UTF-8 (a path,
// query or header echoed into a message): such bytes become U+FFFD. Every
// response body built from request data goes through this.
std::string json_text(const nlohmann::json& j);

}  // namespace rehab::http
