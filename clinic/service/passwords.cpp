#include "clinic/service/passwords.hpp"

#include <array>

#include <sodium.h>

namespace rehab::clinic {

Status init_crypto() {
  static const int rc = sodium_init();  // 0: initialised now, 1: already
  if (rc < 0) return error("libsodium cannot be initialised (no random source?)");
  return {};
}

Status check_password_rules(std::string_view password) {
  if (password.size() < 10) return error("the password must have at least 10 characters");
  if (password.size() > 1024) return error("the password must have at most 1024 bytes");
  if (password.find('\0') != std::string_view::npos) return error("the password must not contain NUL characters");
  return {};
}

Result<std::string> hash_password(std::string_view password, HashCost cost) {
  if (auto ok = init_crypto(); !ok) return tl::unexpected(ok.error());
  unsigned long long ops = crypto_pwhash_OPSLIMIT_INTERACTIVE;
  std::size_t mem = crypto_pwhash_MEMLIMIT_INTERACTIVE;
  switch (cost) {
    case HashCost::kInteractive: break;
    case HashCost::kModerate:
      ops = crypto_pwhash_OPSLIMIT_MODERATE;
      mem = crypto_pwhash_MEMLIMIT_MODERATE;
      break;
    case HashCost::kSensitive:
      ops = crypto_pwhash_OPSLIMIT_SENSITIVE;
      mem = crypto_pwhash_MEMLIMIT_SENSITIVE;
      break;
    case HashCost::kMinimum:
      ops = crypto_pwhash_OPSLIMIT_MIN;
      mem = crypto_pwhash_MEMLIMIT_MIN;
      break;
  }
  std::array<char, crypto_pwhash_STRBYTES> out{};
  if (crypto_pwhash_str_alg(out.data(), password.data(), password.size(), ops, mem, crypto_pwhash_ALG_ARGON2ID13) != 0)
    return error("cannot hash the password (out of memory?)");
  return std::string(out.data());
}

bool verify_password(const std::string& hash, std::string_view password) {
  if (!init_crypto()) return false;
  if (hash.size() >= crypto_pwhash_STRBYTES) return false;
  return crypto_pwhash_str_verify(hash.c_str(), password.data(), password.size()) == 0;
}

std::string new_token() {
  (void)init_crypto();
  std::array<unsigned char, 32> raw{};
  randombytes_buf(raw.data(), raw.size());
  std::array<char, 65> hex{};
  sodium_bin2hex(hex.data(), hex.size(), raw.data(), raw.size());
  sodium_memzero(raw.data(), raw.size());
  return std::string(hex.data());
}

std::string token_hash(std::string_view token) {
  (void)init_crypto();
  std::array<unsigned char, crypto_generichash_BYTES> h{};
  crypto_generichash(h.data(), h.size(), reinterpret_cast<const unsigned char*>(token.data()), token.size(), nullptr, 0);
  std::array<char, crypto_generichash_BYTES * 2 + 1> hex{};
  sodium_bin2hex(hex.data(), hex.size(), h.data(), h.size());
  return std::string(hex.data());
}

std::string random_code(std::size_t n) {
  (void)init_crypto();
  static constexpr char kAlphabet[] = "0123456789ABCDEFGHJKMNPQRSTVWXYZ";  // 32 symbols
  std::string s;
  s.reserve(n);
  for (std::size_t i = 0; i < n; ++i) s.push_back(kAlphabet[randombytes_uniform(32)]);
  return s;
}

}  // namespace rehab::clinic
