// Secure participants for the DDS-Security regression tests of tests/fastdds:
// a throwaway PKI made with deploy/security/rehab-pki and the builtin plugins'
// participant properties for one of its identities.
#pragma once

#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>

#include <sys/wait.h>

#include <cstdlib>
#include <string>
#include <vector>

namespace rehab::fastdds_test {

// A PKI under `pki` (CAs, governance, the clinic identity and one device
// identity per id), made by `src`/deploy/security/rehab-pki. False if a step
// failed.
inline bool make_pki(const std::string& src, const std::string& pki, const std::vector<std::string>& device_ids) {
  const std::string tool = "'" + src + "/deploy/security/rehab-pki'";
  const std::string q = " --pki '" + pki + "' >/dev/null";
  auto ok = [](const std::string& cmd) {
    const int rc = std::system(cmd.c_str());
    return WIFEXITED(rc) && WEXITSTATUS(rc) == 0;
  };
  if (!ok(tool + " init" + q) || !ok(tool + " governance" + q) || !ok(tool + " identity --role clinic" + q)) {
    return false;
  }
  for (const std::string& id : device_ids) {
    if (!ok(tool + " identity --role device --device-id " + id + q)) return false;
  }
  return true;
}

// The builtin authentication (PKI-DH), access control and crypto plugins with
// the identity bundle `bundle` (a rehab-pki identities/<name> directory).
inline void add_builtin_security(eprosima::fastdds::dds::DomainParticipantQos& q, const std::string& bundle) {
  auto set = [&q](const std::string& n, const std::string& v) { q.properties().properties().emplace_back(n, v); };
  const std::string a = "dds.sec.auth.builtin.PKI-DH.", c = "dds.sec.access.builtin.Access-Permissions.";
  set("dds.sec.auth.plugin", "builtin.PKI-DH");
  set("dds.sec.access.plugin", "builtin.Access-Permissions");
  set("dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC");
  set(a + "identity_ca", "file://" + bundle + "/identity_ca.pem");
  set(a + "identity_certificate", "file://" + bundle + "/cert.pem");
  set(a + "private_key", "file://" + bundle + "/key.pem");
  set(c + "permissions_ca", "file://" + bundle + "/permissions_ca.pem");
  set(c + "governance", "file://" + bundle + "/governance.p7s");
  set(c + "permissions", "file://" + bundle + "/permissions.p7s");
}

}  // namespace rehab::fastdds_test
