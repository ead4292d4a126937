// The patient's language tag (idl/contract/language.hpp): what the clinic
// stores and rehab-display takes, and its bound (msg::Prescription::language).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>

#include "idl/contract/language.hpp"

using namespace rehab::contract;
using ::testing::HasSubstr;

TEST(LanguageTag, WellFormedTagsPass) {
  for (const char* tag : {"en", "ar", "zh-Hans", "zh-Hans-CN", "de-CH", "es-419", "sr-Latn-RS", "de-DE-1996",
                          "sl-rozaj", "yue", "ZH-hans"})
    EXPECT_EQ(language_tag_problem(tag), std::nullopt) << tag;
}

TEST(LanguageTag, MalformedTagsSayWhy) {
  EXPECT_THAT(*language_tag_problem(""), HasSubstr("empty"));
  EXPECT_THAT(*language_tag_problem("x"), HasSubstr("2- or 3-letter language"));
  EXPECT_THAT(*language_tag_problem("english"), HasSubstr("2- or 3-letter language"));
  EXPECT_THAT(*language_tag_problem("e1"), HasSubstr("2- or 3-letter language"));
  EXPECT_THAT(*language_tag_problem("en-"), HasSubstr("single hyphens"));
  EXPECT_THAT(*language_tag_problem("en--US"), HasSubstr("single hyphens"));
  EXPECT_THAT(*language_tag_problem("en_US"), HasSubstr("single hyphens"));
  EXPECT_THAT(*language_tag_problem("ar language"), HasSubstr("single hyphens"));
  EXPECT_THAT(*language_tag_problem("de-x-private"), HasSubstr("\"x\""));
  EXPECT_THAT(*language_tag_problem("en-US-u-ca-buddhist"), HasSubstr("extensions"));
  EXPECT_THAT(*language_tag_problem("en-Latn-Latn"), HasSubstr("\"Latn\""));
}

TEST(LanguageTag, TheBoundIsTheIdlsAndRfc5646sMinimum) {
  EXPECT_EQ(kLanguageTagMaxLength, 35u);
  const std::string longest = "de-DE-" + std::string(8, 'a') + "-" + std::string(8, 'b') + "-" + std::string(11, 'c');
  ASSERT_EQ(longest.size(), 35u);
  EXPECT_THAT(*language_tag_problem(longest), HasSubstr("ccccccccccc"));  // a subtag of 11: no variant
  const std::string fits = "de-DE-" + std::string(8, 'a') + "-" + std::string(8, 'b') + "-" + std::string(8, 'c');
  EXPECT_EQ(language_tag_problem(fits), std::nullopt);
  EXPECT_THAT(*language_tag_problem(fits + "-dddddddd"), HasSubstr("more than 35 characters"));
}

TEST(LanguageTag, CanonicalCase) {
  EXPECT_EQ(canonical_language_tag("ZH-hans-cn"), "zh-Hans-CN");
  EXPECT_EQ(canonical_language_tag("AR"), "ar");
  EXPECT_EQ(canonical_language_tag("es-419"), "es-419");
  EXPECT_EQ(canonical_language_tag("DE-de-1996"), "de-DE-1996");
}
