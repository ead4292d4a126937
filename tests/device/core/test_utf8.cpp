// UTF-8 validation and sanitising (device/core/utf8.hpp): the one
// implementation that the document limits, the WebSocket parser, error
// messages and JSON responses share.
#include <gtest/gtest.h>

#include <random>
#include <string>

#include <nlohmann/json.hpp>

#include "device/core/utf8.hpp"

namespace {

using namespace rehab;

TEST(Utf8, Valid) {
  EXPECT_TRUE(utf8::valid(""));
  EXPECT_TRUE(utf8::valid("plain ascii"));
  EXPECT_TRUE(utf8::valid("\xC3\xA9\xE2\x82\xAC\xF0\x9F\x98\x80"));  // é € 😀
  EXPECT_TRUE(utf8::valid("\xED\x9F\xBF\xEE\x80\x80\xF4\x8F\xBF\xBF"));  // U+D7FF U+E000 U+10FFFF
  EXPECT_FALSE(utf8::valid("\xC0\xAF"));          // overlong
  EXPECT_FALSE(utf8::valid("\xE0\x80\xAF"));      // overlong
  EXPECT_FALSE(utf8::valid("\xF0\x80\x80\xAF"));  // overlong
  EXPECT_FALSE(utf8::valid("\xED\xA0\x80"));      // surrogate
  EXPECT_FALSE(utf8::valid("\xF4\x90\x80\x80"));  // beyond U+10FFFF
  EXPECT_FALSE(utf8::valid("\xF5\x80\x80\x80"));  // beyond U+10FFFF
  EXPECT_FALSE(utf8::valid("\xE2\x82"));          // cut
  EXPECT_FALSE(utf8::valid("\x80"));              // lone continuation
  EXPECT_FALSE(utf8::valid("\xFF"));
}

TEST(Utf8, FirstInvalid) {
  EXPECT_EQ(utf8::first_invalid("ok"), utf8::npos);
  EXPECT_EQ(utf8::first_invalid("caf\xC3\xA9\xFF"), 5u);
  EXPECT_EQ(utf8::first_invalid("ab\xE2\x82"), 2u);
}

TEST(Utf8, SanitizeReplacesEachMaximalIllFormedSubpart) {
  EXPECT_EQ(utf8::sanitize("caf\xC3\xA9 ok", "?"), "caf\xC3\xA9 ok");
  EXPECT_EQ(utf8::sanitize("", "?"), "");
  EXPECT_EQ(utf8::sanitize("cut \xC3", "?"), "cut ?");
  EXPECT_EQ(utf8::sanitize("\xE2\x82" "A", "?"), "?A");         // one cut character, one replacement
  EXPECT_EQ(utf8::sanitize("\xF0\x9F\x98", "?"), "?");
  EXPECT_EQ(utf8::sanitize("\xFF\xFEx\xED\xA0\x80", "?"), "??x???");  // a surrogate: three subparts
  EXPECT_EQ(utf8::sanitize("a\x80" "b", utf8::kReplacementCharacter), "a\xEF\xBF\xBD" "b");
  EXPECT_TRUE(utf8::valid(utf8::sanitize("\xC0\xAF\xE0\x80\xF4\x90", utf8::kReplacementCharacter)));
}

// The JSON responses replaced invalid bytes with nlohmann::json's own
// error_handler_t::replace; the shared sanitiser gives the same text, so
// moving json_text onto it changes no response.
TEST(Utf8, SanitizeMatchesNlohmannReplace) {
  std::mt19937 rng(20260101);
  // Bytes that JSON does not escape (no controls, quote or backslash), mostly
  // around the multi-byte lead and continuation ranges.
  std::uniform_int_distribution<int> pick(0, 99);
  std::uniform_int_distribution<int> high(0x80, 0xFF);
  std::uniform_int_distribution<int> ascii(0x20, 0x7E);
  for (int n = 0; n < 20000; ++n) {
    std::string s;
    const int len = 1 + n % 12;
    for (int k = 0; k < len; ++k) {
      int c = pick(rng) < 70 ? high(rng) : ascii(rng);
      if (c == '"' || c == '\\') c = 'x';
      s.push_back(static_cast<char>(c));
    }
    const std::string dumped = nlohmann::json(s).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
    ASSERT_EQ("\"" + utf8::sanitize(s, utf8::kReplacementCharacter) + "\"", dumped) << "input bytes: " << s.size();
  }
}

}  // namespace
