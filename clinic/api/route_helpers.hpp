#pragma once
// Helpers of the API's route handlers (clinic/api/routes.hpp): responses,
// query and path values, typed access to a JSON body, and the JSON shapes
// several routes share. Internal to rehab::clinic_api.
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "clinic/api/api.hpp"

namespace rehab::clinic::api {

using nlohmann::json;

// 200 (or `status`) with j as the body (any stored text made safe UTF-8).
HttpResponse ok(const json& j, int status = 200);
HttpResponse from_error(const Error& e);
HttpResponse from_failure(const Failure& f);
HttpResponse bad_request(const std::string& m);
// 405 with an Allow header.
HttpResponse method_not_allowed(const std::string& allow);

// The non-empty segments of a path ("/api/x/" -> {"api", "x"}).
std::vector<std::string> segments(const std::string& path);
// A query parameter; nullopt when absent or empty.
std::optional<std::string> query(const HttpRequest& r, const std::string& key);
// A whole decimal number, all of s; nullopt otherwise.
std::optional<std::int64_t> to_int(const std::string& s);

// Typed access to a JSON request body; collects every problem.
class Body {
 public:
  explicit Body(const json& j) : j_(j) {}
  std::optional<std::string> str(const std::string& key, bool required = false) {
    auto it = j_.find(key);
    if (it == j_.end() || it->is_null()) {
      if (required) problems_.push_back(key + ": required");
      return std::nullopt;
    }
    if (!it->is_string()) {
      problems_.push_back(key + ": must be a string");
      return std::nullopt;
    }
    return it->get<std::string>();
  }
  std::optional<std::int64_t> integer(const std::string& key, bool required = false) {
    auto it = j_.find(key);
    if (it == j_.end() || it->is_null()) {
      if (required) problems_.push_back(key + ": required");
      return std::nullopt;
    }
    if (!it->is_number_integer() && !it->is_number_unsigned()) {
      problems_.push_back(key + ": must be a whole number");
      return std::nullopt;
    }
    return it->get<std::int64_t>();
  }
  std::optional<bool> boolean(const std::string& key) {
    auto it = j_.find(key);
    if (it == j_.end() || it->is_null()) return std::nullopt;
    if (!it->is_boolean()) {
      problems_.push_back(key + ": must be true or false");
      return std::nullopt;
    }
    return it->get<bool>();
  }
  const json* object(const std::string& key) {
    auto it = j_.find(key);
    if (it == j_.end() || it->is_null()) return nullptr;
    if (!it->is_object()) {
      problems_.push_back(key + ": must be an object");
      return nullptr;
    }
    return &*it;
  }
  // Unknown keys are mistakes of the caller: name them.
  void only(std::initializer_list<const char*> keys) {
    std::set<std::string> known(keys.begin(), keys.end());
    for (auto it = j_.begin(); it != j_.end(); ++it)
      if (known.count(it.key()) == 0u) problems_.push_back(it.key() + ": unknown field");
  }
  bool ok() const { return problems_.empty(); }
  std::string message() const {
    std::string m = "invalid request: ";
    for (std::size_t i = 0; i < problems_.size(); ++i) m += (i ? "; " : "") + problems_[i];
    return m;
  }

 private:
  const json& j_;
  std::vector<std::string> problems_;
};

// A prescription version in brief (device lists, patient pages).
json version_brief(const rx::PrescriptionVersion& v);
// A device with its live status, targets and recording state; its
// last-seen time also as people read it in `zone` (the clinic's:
// last_seen_local with its offset, and time_zone naming the zone).
json status_json(const DeviceStatus& s, const TimeZone& zone);
// Reads {"full_name", "birth_date", "record_number", "contact"} into out;
// every other key or non-string value is a problem.
json identity_from(const json& j, rx::PatientIdentity& out, std::vector<std::string>& problems);

}  // namespace rehab::clinic::api
