#pragma once
// The raw HTTP client of raw_http.hpp over TLS (OpenSSL), and a throw-away
// PKI for the tests: a CA and a server certificate for localhost/127.0.0.1
// made in-process (EC P-256), so that a test needs no openssl command.
#include <openssl/ec.h>
#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/ssl.h>
#include <openssl/x509.h>
#include <openssl/x509v3.h>
#include <fcntl.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/time.h>

#include <chrono>
#include <cstdio>
#include <memory>
#include <string>

#include "tests/services/raw_http.hpp"

namespace rehab::testing {

// A client TLS context. ca_file empty: no CA trusted (every server refused
// when verify is true). verify false: the server's certificate is not
// checked (raw boundary tests that are about the bytes, not the trust).
inline std::shared_ptr<SSL_CTX> client_tls(const std::string& ca_file, bool verify = true) {
  std::shared_ptr<SSL_CTX> ctx(SSL_CTX_new(TLS_client_method()), SSL_CTX_free);
  if (!ctx) return ctx;
  SSL_CTX_set_verify(ctx.get(), verify ? SSL_VERIFY_PEER : SSL_VERIFY_NONE, nullptr);
  if (!ca_file.empty()) SSL_CTX_load_verify_locations(ctx.get(), ca_file.c_str(), nullptr);
  return ctx;
}

// One TLS connection to 127.0.0.1:port: connected and handshaken by the
// constructor (ok() false if either failed; handshake_error() says why).
class RawTlsConnection final : public RawConnection {
 public:
  RawTlsConnection(int port, SSL_CTX* ctx, const std::string& host_name = "localhost") : RawConnection(port) {
    if (fd_ < 0 || ctx == nullptr) return;
    // A blocking socket with timeouts: a server that never answers fails the handshake, it does not hang the test.
    timeval tv{5, 0};
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    ::setsockopt(fd_, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
    ssl_ = SSL_new(ctx);
    SSL_set_fd(ssl_, fd_);
    SSL_set_tlsext_host_name(ssl_, host_name.c_str());
    SSL_set1_host(ssl_, host_name.c_str());
    ERR_clear_error();
    if (SSL_connect(ssl_) != 1) {
      const unsigned long e = ERR_get_error();
      char buf[256] = "closed";
      if (e != 0) ERR_error_string_n(e, buf, sizeof buf);
      error_ = buf;
      if (SSL_get_verify_result(ssl_) != X509_V_OK) error_ += std::string(" / ") + X509_verify_cert_error_string(SSL_get_verify_result(ssl_));
      ::close(fd_);
      fd_ = -1;
      return;
    }
    // From now on reads never block: receive() keeps its own deadline.
    ::fcntl(fd_, F_SETFL, ::fcntl(fd_, F_GETFL, 0) | O_NONBLOCK);
  }
  ~RawTlsConnection() override {
    if (ssl_ != nullptr) SSL_free(ssl_);
  }
  const std::string& handshake_error() const { return error_; }
  std::string protocol() const { return ssl_ != nullptr ? SSL_get_version(ssl_) : ""; }
  std::string cipher() const { return ssl_ != nullptr ? SSL_get_cipher_name(ssl_) : ""; }

 protected:
  ssize_t write_some(const char* p, std::size_t n) override {
    for (int waits = 0; waits < 50; ++waits) {  // at most 5 s for room in the socket
      const int r = SSL_write(ssl_, p, static_cast<int>(n));
      if (r > 0) return r;
      const int e = SSL_get_error(ssl_, r);
      if (e != SSL_ERROR_WANT_WRITE && e != SSL_ERROR_WANT_READ) return -1;
      pollfd pf{fd_, static_cast<short>(e == SSL_ERROR_WANT_WRITE ? POLLOUT : POLLIN), 0};
      ::poll(&pf, 1, 100);
    }
    return -1;
  }
  ssize_t read_some(char* p, std::size_t n) override {
    const int r = SSL_read(ssl_, p, static_cast<int>(n));
    if (r > 0) return r;
    const int e = SSL_get_error(ssl_, r);
    return e == SSL_ERROR_WANT_READ || e == SSL_ERROR_WANT_WRITE ? kNothingYet : 0;
  }
  bool has_buffered() const override { return SSL_pending(ssl_) > 0; }
  void end_sending() override {
    SSL_shutdown(ssl_);  // close_notify
    ::shutdown(fd_, SHUT_WR);
  }

 private:
  SSL* ssl_ = nullptr;
  std::string error_;
};

// exchange() (raw_http.hpp) over TLS.
inline RawResponse exchange_tls(int port, SSL_CTX* ctx, const std::string& request,
                                std::chrono::milliseconds timeout = std::chrono::milliseconds(5000),
                                bool half_close = false) {
  RawTlsConnection c(port, ctx);
  if (!c.ok() || !c.send(request)) return {};
  if (half_close) c.finish_sending();
  return parse_response(c.receive(timeout));
}

// ---- a throw-away PKI

using KeyPtr = std::unique_ptr<EVP_PKEY, void (*)(EVP_PKEY*)>;
using CertPtr = std::unique_ptr<X509, void (*)(X509*)>;

inline KeyPtr new_ec_key() { return KeyPtr(EVP_EC_gen("P-256"), EVP_PKEY_free); }

// A certificate for `key`, valid from `from_s` to `to_s` seconds from now,
// signed by issuer_key (self-signed when issuer is null). `san`: e.g.
// "DNS:localhost,IP:127.0.0.1"; empty for a CA.
inline CertPtr new_cert(EVP_PKEY* key, const std::string& cn, X509* issuer, EVP_PKEY* issuer_key, long from_s,
                        long to_s, const std::string& san) {
  CertPtr c(X509_new(), X509_free);
  X509_set_version(c.get(), 2);
  static long serial = 1;
  ASN1_INTEGER_set(X509_get_serialNumber(c.get()), ++serial);
  X509_gmtime_adj(X509_getm_notBefore(c.get()), from_s);
  X509_gmtime_adj(X509_getm_notAfter(c.get()), to_s);
  X509_set_pubkey(c.get(), key);
  X509_NAME* name = X509_get_subject_name(c.get());
  X509_NAME_add_entry_by_txt(name, "CN", MBSTRING_ASC, reinterpret_cast<const unsigned char*>(cn.c_str()), -1, -1, 0);
  X509_set_issuer_name(c.get(), issuer != nullptr ? X509_get_subject_name(issuer) : name);
  X509V3_CTX v3;
  X509V3_set_ctx(&v3, issuer != nullptr ? issuer : c.get(), c.get(), nullptr, nullptr, 0);
  auto ext = [&](int nid, const std::string& value) {
    if (X509_EXTENSION* e = X509V3_EXT_conf_nid(nullptr, &v3, nid, value.c_str())) {
      X509_add_ext(c.get(), e, -1);
      X509_EXTENSION_free(e);
    }
  };
  if (san.empty()) {
    ext(NID_basic_constraints, "critical,CA:TRUE");
    ext(NID_key_usage, "critical,keyCertSign,cRLSign");
  } else {
    ext(NID_basic_constraints, "critical,CA:FALSE");
    ext(NID_ext_key_usage, "serverAuth");
    ext(NID_subject_alt_name, san);
  }
  X509_sign(c.get(), issuer_key != nullptr ? issuer_key : key, EVP_sha256());
  return c;
}

inline bool write_pem(const std::string& path, X509* cert) {
  std::unique_ptr<FILE, int (*)(FILE*)> f(std::fopen(path.c_str(), "w"), std::fclose);
  return f && PEM_write_X509(f.get(), cert) == 1;
}
inline bool write_pem(const std::string& path, EVP_PKEY* key) {
  std::unique_ptr<FILE, int (*)(FILE*)> f(std::fopen(path.c_str(), "w"), std::fclose);
  if (!f) return false;
  ::chmod(path.c_str(), 0600);
  return PEM_write_PrivateKey(f.get(), key, nullptr, nullptr, 0, nullptr, nullptr) == 1;
}

// In `dir`: ca.pem, and cert.pem + key.pem (0600) of a server for
// localhost and 127.0.0.1, valid from an hour ago for a day
// (expired: from two days ago until a day ago). True when all were written.
inline bool make_test_pki(const std::string& dir, bool expired = false) {
  KeyPtr ca_key = new_ec_key();
  KeyPtr key = new_ec_key();
  if (!ca_key || !key) return false;
  CertPtr ca = new_cert(ca_key.get(), "rehab test CA", nullptr, nullptr, -3600, 86400, "");
  CertPtr cert = expired ? new_cert(key.get(), "localhost", ca.get(), ca_key.get(), -2 * 86400, -86400,
                                    "DNS:localhost,IP:127.0.0.1")
                         : new_cert(key.get(), "localhost", ca.get(), ca_key.get(), -3600, 86400,
                                    "DNS:localhost,IP:127.0.0.1");
  return write_pem(dir + "/ca.pem", ca.get()) && write_pem(dir + "/cert.pem", cert.get()) &&
         write_pem(dir + "/key.pem", key.get());
}

}  // namespace rehab::testing
