// rehab-clinic over HTTPS as deployed: a web certificate issued by
// deploy/security/rehab-pki, the binary started with --tls-cert/--tls-key,
// a client verifying against the PKI's web CA (cpp-httplib, as
// rehab-console uses it) and rehab-console itself; the start-up refusals
// (--allow-remote without TLS, bad certificate or key files). DDS off.
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <httplib.h>

#include "tests/services/process.hpp"

namespace rehab::testing {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

const char* kPassword = "https test password";

std::string quote(const std::string& s) { return "'" + s + "'"; }

struct Outcome {
  int code = -1;
  std::string out;  // stdout and stderr
};

Outcome run(const std::string& command) {
  Outcome r;
  FILE* p = ::popen((command + " 2>&1").c_str(), "r");
  if (p == nullptr) return r;
  char buf[4096];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  const int status = ::pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

std::string read_file(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

class ClinicHttps : public ::testing::Test {
 protected:
  // One PKI for the suite: rehab-pki init, then the web certificate for localhost and 127.0.0.1.
  static void SetUpTestSuite() {
    pki_ = fs::temp_directory_path() / ("rehab-https-pki-" + std::to_string(::getpid()));
    fs::remove_all(pki_);
    const char* src = std::getenv("REHAB_SOURCE_DIR");
    const std::string tool = std::string(src ? src : ".") + "/deploy/security/rehab-pki";
    init_ = run(quote(tool) + " init --pki " + quote(pki_.string()));
    web_ = run(quote(tool) + " web --pki " + quote(pki_.string()) + " --dns localhost --ip 127.0.0.1");
  }
  static void TearDownTestSuite() { fs::remove_all(pki_); }

  void SetUp() override {
    ASSERT_EQ(init_.code, 0) << init_.out;
    ASSERT_EQ(web_.code, 0) << web_.out;
    dir_ = fs::temp_directory_path() / ("rehab-https-" + std::to_string(::getpid()) + "-" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    ::setenv("REHAB_BOOTSTRAP_PASSWORD", kPassword, 1);
    ::setenv("REHAB_CONSOLE_TOKEN_FILE", (dir_ / "token").c_str(), 1);
  }
  void TearDown() override {
    stop();
    fs::remove_all(dir_);
  }

  static fs::path web(const char* f) { return pki_ / "web" / "localhost" / f; }
  std::string clinic_command(const std::string& args) const {
    return quote(binary("rehab-clinic")) + " --db " + quote((dir_ / "c.db").string()) +
           " --port 0 --dds off --bootstrap-admin admin " + args;
  }
  std::string tls_args() const {
    return "--tls-cert " + quote(web("cert.pem").string()) + " --tls-key " + quote(web("key.pem").string());
  }
  // Starts rehab-clinic; returns its URL from the "listening on" line ("" if it did not start).
  std::string start(const std::string& args) {
    fs::remove(dir_ / "out");  // a line of the previous run is not this one's
    pid_ = spawn({"/bin/sh", "-c",
                  "exec " + clinic_command(args) + " >" + quote((dir_ / "out").string()) + " 2>" +
                      quote((dir_ / "err").string())});
    const std::regex listening("listening on (https?)://([^:]+):([0-9]+)");
    for (int i = 0; i < 200; ++i) {
      std::smatch m;
      const std::string out = read_file(dir_ / "out");
      if (std::regex_search(out, m, listening)) {
        port_ = std::stoi(m[3]);
        return m[1].str() + "://" + m[2].str() + ":" + m[3].str();
      }
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ADD_FAILURE() << "rehab-clinic did not start: " << read_file(dir_ / "err");
    return "";
  }
  void stop() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGTERM);
    EXPECT_EQ(wait_exit(pid_, std::chrono::seconds(20)), 0);
    pid_ = -1;
  }
  Outcome console(const std::string& args) {
    return run("REHAB_PASSWORD=" + quote(kPassword) + " " + quote(binary("rehab-console")) + " " + args);
  }

  static inline fs::path pki_;
  static inline Outcome init_, web_;
  fs::path dir_;
  pid_t pid_ = -1;
  int port_ = 0;
};

TEST_F(ClinicHttps, AnswersHealthOverVerifiedHttpsAndTheConsoleLogsIn) {
  const std::string url = start(tls_args());
  ASSERT_EQ(url.rfind("https://127.0.0.1:", 0), 0u) << url;

  // Verified against the web CA of the PKI, by address and by name (both in subjectAltName).
  for (const std::string host : {"127.0.0.1", "localhost"}) {
    SCOPED_TRACE(host);
    httplib::SSLClient c(host, port_);
    c.enable_server_certificate_verification(true);
    c.set_ca_cert_path(web("ca.pem").string());
    auto r = c.Get("/api/health");
    ASSERT_TRUE(r) << httplib::to_string(r.error());
    EXPECT_EQ(r->status, 200);
    EXPECT_THAT(r->body, HasSubstr("\"status\":\"ok\""));
    EXPECT_EQ(r->get_header_value("Strict-Transport-Security"), "max-age=31536000");
  }
  {
    // A client that does not trust the web CA (the system's store) is refused.
    httplib::SSLClient c("127.0.0.1", port_);
    c.enable_server_certificate_verification(true);
    auto r = c.Get("/api/health");
    EXPECT_FALSE(r);
    EXPECT_EQ(r.error(), httplib::Error::SSLServerVerification);
  }

  const std::string ca = " --ca-file " + quote(web("ca.pem").string());
  Outcome r = console("--server " + url + ca + " login --user admin");
  EXPECT_EQ(r.code, 0) << r.out;
  r = console("--server " + url + ca + " patients add --id P-1 --alias https");
  EXPECT_EQ(r.code, 0) << r.out;
  r = console("--server " + url + ca + " patients list");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_THAT(r.out, HasSubstr("P-1"));

  // Without the CA, or with another CA (the DDS identity CA), the console refuses the server.
  r = console("--server " + url + " patients list");
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_THAT(r.out, AllOf(HasSubstr("does not verify"), HasSubstr("--ca-file")));
  r = console("--server " + url + " --ca-file " + quote((pki_ / "ca" / "identity_ca.pem").string()) + " patients list");
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_THAT(r.out, AllOf(HasSubstr("does not verify"), HasSubstr("identity_ca.pem")));
  // --ca-file is for https:// only.
  r = console("--server http://127.0.0.1:1" + ca + " patients list");
  EXPECT_EQ(r.code, 64) << r.out;
  EXPECT_THAT(r.out, HasSubstr("is for an https:// --server"));
  // A CA file that is not there is named before anything is sent.
  r = console("--server " + url + " --ca-file " + quote((dir_ / "none.pem").string()) + " patients list");
  EXPECT_EQ(r.code, 64) << r.out;
  EXPECT_THAT(r.out, HasSubstr((dir_ / "none.pem").string()));
}

TEST_F(ClinicHttps, TheConfigurationFileNamesTheCertificateAndKey) {
  const fs::path config = dir_ / "clinic.toml";
  std::ofstream(config) << "[http]\ntls_cert = \"" << web("cert.pem").string() << "\"\ntls_key = \""
                        << web("key.pem").string() << "\"\n";
  const std::string url = start("--config " + quote(config.string()));
  EXPECT_EQ(url.rfind("https://127.0.0.1:", 0), 0u) << url;
}

TEST_F(ClinicHttps, RehabPkiWebNeedsNamesAndGivesAnOlderPkiItsWebCa) {
  const char* src = std::getenv("REHAB_SOURCE_DIR");
  const std::string tool = quote(std::string(src ? src : ".") + "/deploy/security/rehab-pki");
  const std::string pki = quote((dir_ / "pki").string());
  ASSERT_EQ(run(tool + " init --pki " + pki).code, 0);
  Outcome r = run(tool + " web --pki " + pki);
  EXPECT_EQ(r.code, 64) << r.out;  // usage (the shared exit codes)
  EXPECT_THAT(r.out, AllOf(HasSubstr("--dns"), HasSubstr("--ip")));
  r = run(tool + " web --pki " + pki + " --dns 'clinic example'");
  EXPECT_EQ(r.code, 64) << r.out;  // usage (the shared exit codes)
  EXPECT_THAT(r.out, HasSubstr("'clinic example' is not a host name"));
  r = run(tool + " web --pki " + pki + " --ip 300.1");
  EXPECT_EQ(r.code, 64) << r.out;  // usage (the shared exit codes)
  // A PKI made before the web CA existed gets one on first use; the certificate chains to it, with the key 0600.
  fs::remove(dir_ / "pki" / "ca" / "web_ca.pem");
  fs::remove(dir_ / "pki" / "ca" / "web_ca.key");
  r = run(tool + " web --pki " + pki + " --dns clinic.example --ip 192.0.2.10 --days 30");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_THAT(r.out, HasSubstr("web CA"));
  const fs::path out = dir_ / "pki" / "web" / "clinic.example";
  struct stat st {};
  ASSERT_EQ(::stat((out / "key.pem").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  r = run("openssl verify -purpose sslserver -CAfile " + quote((out / "ca.pem").string()) + " " +
          quote((out / "cert.pem").string()));
  EXPECT_EQ(r.code, 0) << r.out;
  r = run("openssl x509 -noout -ext subjectAltName -in " + quote((out / "cert.pem").string()));
  EXPECT_THAT(r.out, AllOf(HasSubstr("DNS:clinic.example"), HasSubstr("IP Address:192.0.2.10")));
  // Not a DDS identity: the identity CA did not sign it.
  r = run("openssl verify -CAfile " + quote((dir_ / "pki" / "ca" / "identity_ca.pem").string()) + " " +
          quote((out / "cert.pem").string()));
  EXPECT_NE(r.code, 0) << r.out;
}

TEST_F(ClinicHttps, PlainLoopbackHttpHasNoHsts) {
  const std::string url = start("");
  ASSERT_EQ(url.rfind("http://127.0.0.1:", 0), 0u) << url;
  httplib::Client c("127.0.0.1", port_);
  auto r = c.Get("/api/health");
  ASSERT_TRUE(r) << httplib::to_string(r.error());
  EXPECT_EQ(r->status, 200);
  EXPECT_FALSE(r->has_header("Strict-Transport-Security"));
}

TEST_F(ClinicHttps, AllowRemoteWithoutTlsIsRefusedUnlessInsecureHttp) {
  Outcome r = run(clinic_command("--listen 0.0.0.0 --allow-remote"));
  EXPECT_EQ(r.code, 64) << r.out;
  EXPECT_THAT(r.out, AllOf(HasSubstr("--tls-cert"), HasSubstr("--insecure-http")));
  EXPECT_FALSE(fs::exists(dir_ / "c.db")) << "refused before the database was opened";

  std::string url = start("--listen 0.0.0.0 --allow-remote --insecure-http");
  EXPECT_EQ(url.rfind("http://0.0.0.0:", 0), 0u) << url;
  stop();
  url = start("--listen 0.0.0.0 --allow-remote " + tls_args());
  EXPECT_EQ(url.rfind("https://0.0.0.0:", 0), 0u) << url;
}

TEST_F(ClinicHttps, BadCertificateOrKeyFilesFailNamingTheFile) {
  const std::string cert = web("cert.pem").string(), key = web("key.pem").string();
  const std::string missing = (dir_ / "missing.pem").string();
  Outcome r = run(clinic_command("--tls-cert " + quote(missing) + " --tls-key " + quote(key)));
  EXPECT_EQ(r.code, 64) << r.out;
  EXPECT_THAT(r.out, AllOf(HasSubstr(missing), HasSubstr("No such file")));

  const std::string garbage = (dir_ / "garbage.pem").string();
  std::ofstream(garbage) << "-----BEGIN CERTIFICATE-----\nnot base64\n-----END CERTIFICATE-----\n";
  ::chmod(garbage.c_str(), 0600);
  r = run(clinic_command("--tls-cert " + quote(garbage) + " --tls-key " + quote(key)));
  EXPECT_EQ(r.code, 64) << r.out;
  EXPECT_THAT(r.out, HasSubstr("TLS certificate " + garbage + ": "));
  r = run(clinic_command("--tls-cert " + quote(cert) + " --tls-key " + quote(garbage)));
  EXPECT_EQ(r.code, 64) << r.out;
  EXPECT_THAT(r.out, HasSubstr("TLS key " + garbage + ": "));

  // A copy of the key that everybody may read.
  const std::string open_key = (dir_ / "key.pem").string();
  fs::copy_file(key, open_key);
  ::chmod(open_key.c_str(), 0644);
  r = run(clinic_command("--tls-cert " + quote(cert) + " --tls-key " + quote(open_key)));
  EXPECT_EQ(r.code, 64) << r.out;
  EXPECT_THAT(r.out, AllOf(HasSubstr(open_key), HasSubstr("mode 0644"), HasSubstr("chmod 0600")));

  r = run(clinic_command("--tls-cert " + quote(cert)));
  EXPECT_EQ(r.code, 64) << r.out;
  EXPECT_THAT(r.out, HasSubstr("--tls-key"));
  EXPECT_FALSE(fs::exists(dir_ / "c.db")) << "refused before the database was opened";
}

}  // namespace
}  // namespace rehab::testing
