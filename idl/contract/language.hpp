#pragma once
// The patient's language: a BCP 47 tag (RFC 5646) as the clinic stores it
// on the patient record and sends it with the prescription
// (msg::Prescription::language, string<35>), and as rehab-display takes it
// from its --language option. Plain functions, thread-safe.
#include <cstddef>
#include <optional>
#include <string>
#include <string_view>

namespace rehab::contract {

// Characters of a language tag (msg::LanguageTag; RFC 5646 section 4.4.1
// asks for at least 35).
inline constexpr std::size_t kLanguageTagMaxLength = 35;

// Why `tag` is not a well-formed language tag ("" is not one either), or
// nullopt when it is: language (2-3 letters) [-script (4 letters)]
// [-region (2 letters or 3 digits)] [-variant (5-8 alphanumerics, or a
// digit and 3 alphanumerics)]..., e.g. "ar", "zh-Hans", "de-CH",
// "es-419". Extensions and private use are refused (the patient page
// cannot use them).
std::optional<std::string> language_tag_problem(std::string_view tag);

// The tag in its canonical case (language lower, Script title, REGION
// upper): "ZH-hans-cn" -> "zh-Hans-CN". Only for well-formed tags.
std::string canonical_language_tag(std::string_view tag);

}  // namespace rehab::contract
