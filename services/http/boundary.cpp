#include "services/http/boundary.hpp"

namespace rehab::http {

std::string json_text(const nlohmann::json& j) {
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace rehab::http
