#include "clinic/console/transport.hpp"

#include <sstream>
#include <utility>

#include <httplib.h>

#include "clinic/api/api.hpp"
#include "clinic/service/core.hpp"

namespace rehab::console {

using nlohmann::json;

namespace {

class HttpTransport final : public Transport {
 public:
  explicit HttpTransport(std::string url) : url_(std::move(url)), client_(url_) {
    client_.set_connection_timeout(5, 0);
    client_.set_read_timeout(60, 0);
  }
  Reply call(const std::string& method, const std::string& path, const json* body, const std::string& token) override {
    httplib::Headers h;
    if (!token.empty()) h.emplace("Authorization", "Bearer " + token);
    httplib::Result r{nullptr, httplib::Error::Unknown};
    const std::string payload = body ? body->dump() : "";
    if (method == "GET") {
      r = client_.Get(path, h);
    } else if (method == "POST") {
      r = client_.Post(path, h, payload, "application/json");
    } else if (method == "PATCH") {
      r = client_.Patch(path, h, payload, "application/json");
    } else if (method == "PUT") {
      r = client_.Put(path, h, payload, "application/json");
    }
    Reply out;
    if (!r) {
      out.transport_error = "cannot reach rehab-clinic at " + url_ + " (" + httplib::to_string(r.error()) +
                            "); is it running? (--server URL)";
      return out;
    }
    out.status = r->status;
    out.body = json::parse(r->body, nullptr, false);
    if (out.body.is_discarded()) out.body = json{{"error", {{"message", "the server sent no JSON (HTTP " +
                                                                           std::to_string(r->status) + ")"}}}};
    return out;
  }

 private:
  std::string url_;
  httplib::Client client_;
};

// --db: the API in-process on a local database.
class LocalTransport final : public Transport {
 public:
  explicit LocalTransport(std::unique_ptr<clinic::ClinicCore> core, clinic::Principal who)
      : core_(std::move(core)), router_(*core_, who) {}
  Reply call(const std::string& method, const std::string& path, const json* body, const std::string&) override {
    clinic::HttpRequest r;
    r.method = method;
    const auto q = path.find('?');
    r.path = path.substr(0, q);
    if (q != std::string::npos) {
      std::stringstream ss(path.substr(q + 1));
      std::string kv;
      while (std::getline(ss, kv, '&')) {
        const auto e = kv.find('=');
        r.query.emplace(kv.substr(0, e), e == std::string::npos ? "" : kv.substr(e + 1));
      }
    }
    if (body) {
      r.body = body->dump();
      r.content_type = "application/json";
    }
    r.remote = "local";
    const clinic::HttpResponse resp = router_.handle(r);
    return Reply{resp.status, json::parse(resp.body, nullptr, false), {}};
  }

 private:
  std::unique_ptr<clinic::ClinicCore> core_;
  clinic::ApiRouter router_;
};

}  // namespace

std::unique_ptr<Transport> http_transport(const std::string& url) { return std::make_unique<HttpTransport>(url); }

std::unique_ptr<Transport> local_transport(std::unique_ptr<prescription::ClinicStore> store, clinic::Principal who) {
  return std::make_unique<LocalTransport>(std::make_unique<clinic::ClinicCore>(std::move(store), clinic::CoreOptions{}),
                                          std::move(who));
}

}  // namespace rehab::console
