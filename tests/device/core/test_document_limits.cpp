// The document limits: what check_json / check_toml / check_tree refuse
// (depth, numbers beyond double range, UTF-8, sizes) with line, column and
// path, and that every plan and configuration file shipped in deploy/ passes.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include <unistd.h>

#include <nlohmann/json.hpp>

#include "device/core/document_limits.hpp"

namespace rehab::doc {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr Limits kSmall{4096, 4, 16, 5};

std::string deep_json(std::size_t depth) { return std::string(depth, '[') + std::string(depth, ']'); }

TEST(CheckJson, RefusesDeepNestingWithoutRecursion) {
  auto r = check_json(deep_json(100000), kRequestBody);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("nested deeper than 32 levels"));
  EXPECT_EQ(r.error().line, 1u);
  EXPECT_EQ(r.error().column, 33u);  // the 33rd '['
  std::string path;  // the 33rd array is element 0 of the 32nd
  for (int i = 0; i < 32; ++i) path += "[0]";
  EXPECT_EQ(r.error().path, path);
  EXPECT_TRUE(check_json(deep_json(32), kRequestBody));
  // A deeper limit: the path in the message is cut to 100 bytes.
  r = check_json(deep_json(100), Limits{4096, 64, 16, 5});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().path.size(), 100u);
  EXPECT_TRUE(r.error().path.ends_with("...")) << r.error().path;
}

TEST(CheckJson, NamesThePathOfADeepValue) {
  const std::string text = "{\"plan\": {\"blocks\": [{\"x\": [[[[1]]]]}]}}";
  auto r = check_json(text, Limits{4096, 6, 100, 100});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().path, "plan.blocks[0].x[0][0]");
  const std::size_t column = text.find("[[[[") + 3;  // the third of them, 1-based
  EXPECT_EQ(r.error().describe(),
            "line 1, column " + std::to_string(column) + " (plan.blocks[0].x[0][0]): " + r.error().message);
}

TEST(CheckJson, RefusesNumbersBeyondDoubleRangeNamingTheField) {
  const std::string text = "{\n  \"blocks\": [\n    {\"mode\": \"x\", \"speed_mm_s\": 1e400}\n  ]\n}\n";
  auto r = check_json(text, kPlanDocument);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().line, 3u);
  EXPECT_EQ(r.error().column, std::string("    {\"mode\": \"x\", \"speed_mm_s\": ").size() + 1);
  EXPECT_EQ(r.error().path, "blocks[0].speed_mm_s");
  EXPECT_THAT(r.error().message, HasSubstr("the number 1e400 is outside the range of a double"));
  for (const char* big : {"-1e400", "1.8e308", "0.001e312", "1E+309"})
    EXPECT_FALSE(check_json(std::string("{\"a\": ") + big + "}", kPlanDocument)) << big;
  EXPECT_FALSE(check_json("[" + std::string(400, '9') + "]", kPlanDocument));  // an integer past 1e308
  // In range, or reading as zero (as nlohmann reads it): accepted.
  for (const char* ok : {"1e-400", "-0.0", "1.7e308", "0.00000e999", "123456789012345678901234567890", "5e-324"})
    EXPECT_TRUE(check_json(std::string("{\"a\": ") + ok + "}", kPlanDocument)) << ok;
}

TEST(CheckJson, RefusesInvalidUtf8NamingWhere) {
  auto r = check_json("{\"notes\": \"caf\xC3\"}", kPlanDocument);  // truncated sequence
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().path, "notes");
  EXPECT_EQ(r.error().column, 15u);
  EXPECT_THAT(r.error().message, HasSubstr("invalid UTF-8 (byte 0xC3)"));
  r = check_json("{\"limits\": {\"k\xFF\": 1}}", kPlanDocument);  // in a key
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().path, "limits.k");
  r = check_json("[1, 2]\n\xED\xA0\x80", kPlanDocument);  // a surrogate, outside any string
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().line, 2u);
  EXPECT_EQ(r.error().column, 1u);
  EXPECT_FALSE(check_json("\"\xC0\xAF\"", kPlanDocument));  // overlong
  EXPECT_TRUE(check_json("{\"notes\": \"caf\xC3\xA9 \xF0\x9F\x98\x80\"}", kPlanDocument));
}

TEST(CheckJson, LimitsStringsArraysObjectsAndSize) {
  EXPECT_FALSE(check_json("[\"" + std::string(17, 'a') + "\"]", kSmall));
  EXPECT_TRUE(check_json("[\"" + std::string(16, 'a') + "\"]", kSmall));
  auto r = check_json("{\"" + std::string(17, 'k') + "\": 1}", kSmall);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("a key longer than 16 bytes"));
  r = check_json("[1,2,3,4,5,6]", kSmall);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("more than 5 elements"));
  EXPECT_EQ(r.error().path, "[5]");
  EXPECT_TRUE(check_json("[1,2,3,4,5]", kSmall));
  EXPECT_FALSE(check_json("{\"a\":1,\"b\":2,\"c\":3,\"d\":4,\"e\":5,\"f\":6}", kSmall));
  EXPECT_FALSE(check_json(std::string(4097, ' '), kSmall));
  // Escaped quotes and brackets inside strings are not structure.
  EXPECT_TRUE(check_json("[\"\\\"[[[[[[[[\", \"]]]\"]", kSmall));
}

std::string deep_dotted(std::size_t parts) {
  std::string s = "x = 1\n";
  for (std::size_t i = 0; i < parts; ++i) s += i ? ".a" : "a";
  return s + " = 1\n";
}

TEST(CheckToml, RefusesDeepDottedKeysHeadersAndInlineValues) {
  auto r = check_toml(deep_dotted(100000), kConfigFile);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().line, 2u);
  EXPECT_THAT(r.error().message, HasSubstr("nested deeper than 16 levels"));
  EXPECT_TRUE(check_toml(deep_dotted(16), kConfigFile));  // 15 tables below the root
  EXPECT_FALSE(check_toml(deep_dotted(17), kConfigFile));

  std::string header = "[a";
  for (int i = 0; i < 20; ++i) header += ".b";
  EXPECT_FALSE(check_toml(header + "]\nx = 1\n", kConfigFile));
  EXPECT_FALSE(check_toml("x = " + deep_json(100000) + "\n", kConfigFile));
  r = check_toml("[[blocks]]\nmode = 1\n[[blocks]]\nrom = [[[[1]]]]\n", kSmall);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().path, "blocks[1].rom[0]");
  EXPECT_EQ(r.error().line, 4u);
  EXPECT_FALSE(check_toml("t = { a.b.c.d = 1 }\n", kSmall));
  EXPECT_TRUE(check_toml("t = { a.b = 1 }\n", kSmall));
}

TEST(CheckToml, StringsAndCommentsAreNotStructure) {
  const std::string text =
      "# [[[[[[[[ a.b.c.d.e.f\n"
      "s = \"[[[[[[[[ \\\" {{{{{{\"\n"
      "l = '[[[[[[[[[[ a.b.c.d'\n"
      "m = \"\"\"\n[[[[[[[[\n\"\"\"\n"
      "n = '''\n{{{{{{{{{{\n'''\n"
      "\"q.u.o.t.e.d\" = 1\n"
      "arr = [ # [[[[[[[[\n  1, 2,\n]\n";
  const Limits lim{4096, 4, 100, 5};
  auto r = check_toml(text, lim);
  EXPECT_TRUE(r) << r.error().describe();
}

TEST(CheckToml, RefusesInvalidUtf8LongStringsAndBigInlineValues) {
  auto r = check_toml("[limits]\nnotes = \"ok \xFF\"\n", kConfigFile);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().line, 2u);
  EXPECT_EQ(r.error().column, 13u);
  EXPECT_EQ(r.error().path, "limits.notes");
  EXPECT_FALSE(check_toml("# comment \xC3\x28\n", kConfigFile));
  EXPECT_FALSE(check_toml("s = \"" + std::string(17, 'a') + "\"\n", kSmall));
  EXPECT_FALSE(check_toml(std::string(17, 'k') + " = 1\n", kSmall));
  EXPECT_FALSE(check_toml("a = [1,2,3,4,5,6]\n", kSmall));
  EXPECT_FALSE(check_toml("a = {b=1,c=2,d=3,e=4,f=5,g=6}\n", kSmall));
  EXPECT_TRUE(check_toml("a = [1,2,3,4,5]\n", kSmall));
}

TEST(Utf8Safe, ReplacesEveryIllFormedSubpart) {
  EXPECT_EQ(utf8_safe("caf\xC3\xA9 ok"), "caf\xC3\xA9 ok");
  EXPECT_EQ(utf8_safe("cut \xC3"), "cut ?");
  EXPECT_EQ(utf8_safe("\xFF\xFEx\xED\xA0\x80"), "??x???");
  // A cut character is one ill-formed subpart: one '?' (utf8::sanitize), as JSON responses get one U+FFFD.
  EXPECT_EQ(utf8_safe("\xE2\x82" "A"), "?A");
  EXPECT_EQ(utf8_safe(""), "");
}

std::string source_dir() {
  if (const char* s = std::getenv("REHAB_SOURCE_DIR")) return s;
  return REHAB_TEST_SOURCE_DIR;
}

// No false alarm on the real documents: every plan and configuration shipped.
TEST(DocumentLimits, ShippedPlansAndConfigurationsPass) {
  int n = 0;
  for (const auto& e : fs::recursive_directory_iterator(fs::path(source_dir()) / "deploy")) {
    const auto ext = e.path().extension();
    if (ext != ".toml" && ext != ".json") continue;
    std::ifstream in(e.path(), std::ios::binary);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const bool plan = e.path().string().find("plans") != std::string::npos ||
                      e.path().string().find("demo") != std::string::npos;
    const Limits& lim = plan ? kPlanDocument : kConfigFile;
    auto r = ext == ".toml" ? check_toml(text, lim) : check_json(text, lim);
    EXPECT_TRUE(r) << e.path() << ": " << r.error().describe();
    ++n;
  }
  EXPECT_GE(n, 10);
}

TEST(CheckTree, RefusesADeepTreeBuiltElsewhere) {
  nlohmann::json root = nlohmann::json::object();
  nlohmann::json* cur = &root;
  for (int i = 0; i < 100000; ++i) cur = &((*cur)["a"] = nlohmann::json::object());
  auto r = check_tree(root, kPlanDocument);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("nested deeper than 16 levels"));
  std::string path = "a";
  for (int i = 1; i < 16; ++i) path += ".a";
  EXPECT_EQ(r.error().path, path);
  EXPECT_EQ(r.error().describe(), path + ": " + r.error().message);

  nlohmann::json block = nlohmann::json::object();
  block["rom"] = nlohmann::json::array({1, 2});
  block["s"] = std::string(10, 'x');
  nlohmann::json ok = nlohmann::json::object();
  ok["blocks"] = nlohmann::json::array({block});
  EXPECT_TRUE(check_tree(ok, kSmall));
  ok["blocks"][0]["s"] = std::string(17, 'x');
  r = check_tree(ok, kSmall);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().path, "blocks[0].s");
  EXPECT_FALSE(check_tree(nlohmann::json::array({1, 2, 3, 4, 5, 6}), kSmall));
}

TEST(ReadFile, RefusesAnOversizedFileNamingIt) {
  const fs::path p = fs::temp_directory_path() / ("rehab-doc-limits-" + std::to_string(::getpid()) + ".txt");
  {
    std::ofstream f(p, std::ios::binary);
    f << std::string(200 * 1024, 'x');
  }
  auto r = read_file(p.string(), 100 * 1024, "plan file");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message, "plan file " + p.string() + " is larger than 102400 bytes");
  auto ok = read_file(p.string(), 200 * 1024, "plan file");
  ASSERT_TRUE(ok) << ok.error().message;
  EXPECT_EQ(ok->size(), 200u * 1024);
  fs::remove(p);
  auto missing = read_file(p.string(), 10, "plan file");
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().message, "cannot read plan file " + p.string());
}

}  // namespace
}  // namespace rehab::doc
