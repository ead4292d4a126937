#pragma once
// How rehab-console reaches the clinic's JSON API: over HTTP (--server) or
// in-process on a clinic database (--db: the same ApiRouter, acting as a
// local console, i.e. admin). One call per request, with the session token
// (ignored in-process).
//
// Thread safety: a Transport serves one thread at a time.
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "clinic/prescription/store.hpp"
#include "device/core/result.hpp"
#include "clinic/service/types.hpp"

namespace rehab::console {

struct Reply {
  int status = 0;  // 0: no reply (unreachable)
  nlohmann::json body;  // the reply parsed as JSON (an error object when it is not JSON)
  std::string text;     // the reply as sent (an HTML report)
  std::string content_type;
  std::string transport_error;
};

class Transport {
 public:
  virtual ~Transport() = default;
  virtual Reply call(const std::string& method, const std::string& path, const nlohmann::json* body,
                     const std::string& token) = 0;
};

// --server URL (http:// or https://): 5 s to connect, 60 s per reply.
// https:// verifies the server's certificate (chain and host name) against
// `ca_file` (PEM CA certificates, e.g. the clinic's web CA from rehab-pki),
// or the system's CA store when it is empty; a call to a server whose
// certificate does not verify fails with a message saying why. Errors here:
// `ca_file` unreadable or holding no certificate, or given for http://.
Result<std::unique_ptr<Transport>> http_transport(const std::string& url, const std::string& ca_file = "");
// --db: a ClinicCore on `store`, every call acting as `who` (a local principal).
std::unique_ptr<Transport> local_transport(std::unique_ptr<prescription::ClinicStore> store, clinic::Principal who);

}  // namespace rehab::console
