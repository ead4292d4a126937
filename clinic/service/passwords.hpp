#pragma once
// Passwords and session tokens for therapist login (libsodium).
//
// Passwords are stored as crypto_pwhash_str strings: Argon2id with a random
// salt, the cost parameters encoded in the string (so verification keeps
// working when the default cost is raised). Session tokens are 32 random
// bytes (64 hex characters); the database keeps only their BLAKE2b-256
// hash, so a copy of the database does not log anyone in.
//
// Thread safety: every function is thread-safe (libsodium is initialised
// once). hash_password and verify_password take tens to hundreds of
// milliseconds and up to 64 MiB by design (interactive cost): never call
// them under a lock other requests need.
#include <string>
#include <string_view>

#include "device/core/result.hpp"

namespace rehab::clinic {

enum class HashCost {
  kInteractive,  // libsodium OPSLIMIT/MEMLIMIT_INTERACTIVE: the default
  kModerate,     // ..._MODERATE
  kSensitive,    // ..._SENSITIVE
  kMinimum,      // ..._MIN: unit tests only, never for real accounts
};

// Fails only if libsodium cannot be initialised.
Status init_crypto();

// Password rules: 10..1024 bytes, no NUL. The message names what is wrong.
Status check_password_rules(std::string_view password);
Result<std::string> hash_password(std::string_view password, HashCost cost);
// False for a wrong password or a malformed hash.
bool verify_password(const std::string& hash, std::string_view password);

// 64 hex characters from the operating system's random source.
std::string new_token();
// Hex BLAKE2b-256 of a token (what the store keeps).
std::string token_hash(std::string_view token);
// n random characters of [0-9A-Z] without I, L, O, U (for pseudonymous ids).
std::string random_code(std::size_t n);

}  // namespace rehab::clinic
