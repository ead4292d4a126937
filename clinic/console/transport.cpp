#include "clinic/console/transport.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <utility>

#include <httplib.h>
#include <openssl/err.h>
#include <openssl/x509.h>
#include <openssl/x509_vfy.h>

#include "clinic/api/api.hpp"
#include "clinic/service/core.hpp"

namespace rehab::console {

using nlohmann::json;

namespace {

class HttpTransport final : public Transport {
 public:
  HttpTransport(std::string url, std::string ca_file) : url_(std::move(url)), ca_file_(std::move(ca_file)), client_(url_) {
    client_.set_connection_timeout(5, 0);
    client_.set_read_timeout(60, 0);
    if (url_.rfind("https://", 0) == 0) {
      client_.enable_server_certificate_verification(true);
      if (!ca_file_.empty()) client_.set_ca_cert_path(ca_file_);
    }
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
    if (!r && r.error() == httplib::Error::SSLServerVerification) {
      const long v = client_.get_openssl_verify_result();
      const std::string why = v != X509_V_OK ? X509_verify_cert_error_string(v)
                                             : "it does not name the host of " + url_ + " (subjectAltName)";
      out.transport_error = "refusing rehab-clinic at " + url_ + ": its TLS certificate does not verify against " +
                            (ca_file_.empty() ? std::string("the system's CA certificates") : "--ca-file " + ca_file_) +
                            " (" + why + ")" +
                            (ca_file_.empty() ? "; give the clinic's CA certificate with --ca-file FILE" : "");
      return out;
    }
    if (!r) {
      out.transport_error = "cannot reach rehab-clinic at " + url_ + " (" + httplib::to_string(r.error()) +
                            "); is it running? (--server URL)";
      return out;
    }
    out.status = r->status;
    out.text = r->body;
    out.content_type = r->get_header_value("Content-Type");
    out.body = json::parse(r->body, nullptr, false);
    if (out.body.is_discarded()) out.body = json{{"error", {{"message", "the server sent no JSON (HTTP " +
                                                                           std::to_string(r->status) + ")"}}}};
    return out;
  }

 private:
  std::string url_;
  std::string ca_file_;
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
    Reply out{resp.status, json::parse(resp.body, nullptr, false), resp.body, resp.content_type, {}};
    if (out.body.is_discarded())
      out.body = json{{"error", {{"message", "the server sent no JSON (HTTP " + std::to_string(resp.status) + ")"}}}};
    return out;
  }

 private:
  std::unique_ptr<clinic::ClinicCore> core_;
  clinic::ApiRouter router_;
};

}  // namespace

Result<std::unique_ptr<Transport>> http_transport(const std::string& url, const std::string& ca_file) {
  if (!ca_file.empty()) {
    if (url.rfind("https://", 0) != 0) return error("--ca-file " + ca_file + " is for an https:// --server, not " + url);
    // Read now, so that a wrong file is named before anything is sent.
    if (std::FILE* f = std::fopen(ca_file.c_str(), "r")) {
      std::fclose(f);
    } else {
      return error("--ca-file " + ca_file + ": " + std::strerror(errno));
    }
    std::unique_ptr<X509_STORE, void (*)(X509_STORE*)> store(X509_STORE_new(), X509_STORE_free);
    ERR_clear_error();
    if (!store || X509_STORE_load_file(store.get(), ca_file.c_str()) != 1) {
      const unsigned long e = ERR_get_error();
      const char* reason = e != 0 ? ERR_reason_error_string(e) : nullptr;
      ERR_clear_error();
      return error("--ca-file " + ca_file + ": cannot read CA certificates from it (" +
                   (reason != nullptr ? reason : "no PEM certificate in it") + ")");
    }
  }
  return std::make_unique<HttpTransport>(url, ca_file);
}

std::unique_ptr<Transport> local_transport(std::unique_ptr<prescription::ClinicStore> store, clinic::Principal who) {
  return std::make_unique<LocalTransport>(std::make_unique<clinic::ClinicCore>(std::move(store), clinic::CoreOptions{}),
                                          std::move(who));
}

}  // namespace rehab::console
