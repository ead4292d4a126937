// Secure participants for the DDS-Security regression tests of tests/fastdds:
// a throwaway PKI made with deploy/security/rehab-pki and the builtin plugins'
// participant properties for one of its identities.
#pragma once

#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>

#include <stdlib.h>
#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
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

// A test's whole run: a throwaway PKI (the clinic and device_ids) in a
// temporary directory named after `name`, made with the rehab-pki of
// REHAB_SOURCE_DIR (else source_dir), then check(pki dir), then the
// directory removed. Returns check's exit code, 3 if the set-up failed, and
// prints the verdict.
inline int with_throwaway_pki(const std::string& name, const std::vector<std::string>& device_ids,
                              const char* source_dir, const std::function<int(const std::string&)>& check) {
  const char* env_src = std::getenv("REHAB_SOURCE_DIR");
  const std::string src = env_src ? env_src : source_dir;
  std::string tmpl = "/tmp/rehab-" + name + ".XXXXXX";
  if (mkdtemp(tmpl.data()) == nullptr) return 3;
  const std::string pki = tmpl + "/pki";
  int rc = 3;
  if (make_pki(src, pki, device_ids)) {
    rc = check(pki);
  } else {
    std::fprintf(stderr, "set-up failed (rehab-pki from %s)\n", src.c_str());
  }
  std::filesystem::remove_all(tmpl);
  std::printf("%s (exit %d)\n", rc == 0 ? "passed" : "FAILED", rc);
  return rc;
}

}  // namespace rehab::fastdds_test
