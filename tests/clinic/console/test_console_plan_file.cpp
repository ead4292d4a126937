// The plan files rehab-console sends: refused on the console's side with one
// line naming the file and the problem (1e400, bytes that are not UTF-8, too
// large, too deep), by read_plan_file and by the rehab-console binary itself
// (which aborted on these before: an uncaught json exception).
#include <sys/wait.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "clinic/console/plan_file.hpp"
#include "device/core/document_limits.hpp"
#include "tests/support/temp_dir.hpp"

namespace rehab::console {
namespace {

using ::testing::HasSubstr;
using Kind = PlanFileError::Kind;

std::string source_dir() {
  if (const char* s = std::getenv("REHAB_SOURCE_DIR")) return s;
  return REHAB_TEST_SOURCE_DIR;
}
std::string shipped_plan() { return rehab::testing::read_all(source_dir() + "/deploy/clinic/plans/ulrr-short.json"); }

class PlanFiles : public ::testing::Test {
 protected:
  std::string write(const std::string& name, const std::string& text) {
    const std::string p = dir_.file(name);
    std::ofstream(p, std::ios::binary) << text;
    return p;
  }
  std::string with_1e400() {
    std::string t = shipped_plan();
    const auto at = t.find("\"speed_mm_s\": 100");
    EXPECT_NE(at, std::string::npos);
    return t.replace(at, 17, "\"speed_mm_s\": 1e400");
  }
  std::string with_bad_utf8() {
    std::string t = shipped_plan();
    const auto at = t.find('{');
    return t.insert(at + 1, "\n  \"notes\": \"caf\xFF\",");
  }
  rehab::testing::TempDir dir_{"rehab-console-plan"};
};

TEST_F(PlanFiles, NumberBeyondDoubleRangeIsNamed) {
  const std::string p = write("big.json", with_1e400());
  auto r = read_plan_file(p, std::nullopt);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, Kind::kMalformed);
  EXPECT_THAT(r.error().message, ::testing::StartsWith("plan file " + p + ": blocks[0].speed_mm_s: line "));
  EXPECT_THAT(r.error().message, HasSubstr("the number 1e400 is outside the range of a double"));
}

TEST_F(PlanFiles, InvalidUtf8IsNamedAndTheMessageIsUtf8) {
  for (const char* name : {"bad.json", "bad.toml"}) {
    const bool json = std::string(name).ends_with(".json");
    const std::string p = write(name, json ? with_bad_utf8() : "model = \"ulrr\"\nnotes = \"caf\xFF\"\n");
    auto r = read_plan_file(p, std::nullopt);
    ASSERT_FALSE(r) << name;
    EXPECT_EQ(r.error().kind, Kind::kMalformed);
    EXPECT_THAT(r.error().message, HasSubstr("plan file " + p + ": notes: line 2, column "));
    EXPECT_THAT(r.error().message, HasSubstr("invalid UTF-8 (byte 0xFF)"));
    EXPECT_TRUE(doc::check_utf8(r.error().message)) << name;
  }
}

TEST_F(PlanFiles, OversizedAndMissingFilesAreUnreadable) {
  const std::string p = write("huge.toml", "notes = \"x\"\n" + std::string(300 * 1024, '#'));
  auto r = read_plan_file(p, std::nullopt);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, Kind::kUnreadable);
  EXPECT_EQ(r.error().message, "plan file " + p + " is larger than 262144 bytes");
  r = read_plan_file(dir_.file("none.toml"), std::nullopt);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("cannot read plan file"));
  r = read_plan_file(write("plan.txt", "x"), std::nullopt);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("use --format toml|json"));
}

TEST_F(PlanFiles, AShippedPlanIsReadAsItIs) {
  const std::string p = write("ok.json", shipped_plan());
  auto r = read_plan_file(p, std::nullopt);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->text, shipped_plan());
  EXPECT_EQ(r->format, prescription::PlanFormat::kJson);
}

// The binary, on a local database: exit 6 and one line on stderr, no abort.
struct ConsoleRun {
  int exit_code = -1;  // -1: killed by a signal
  int signal = 0;
  std::string err;
};
ConsoleRun console(const rehab::testing::TempDir& dir, const std::string& args) {
  const std::string err = dir.file("stderr");
  const std::string cmd = std::string(REHAB_CONSOLE_BIN) + " --db " + dir.file("c.db") + " " + args + " 2>" + err +
                          " >/dev/null";
  const int st = std::system(cmd.c_str());
  ConsoleRun r;
  if (WIFEXITED(st)) r.exit_code = WEXITSTATUS(st);
  if (WIFSIGNALED(st)) r.signal = WTERMSIG(st);
  // A shell reports a child killed by a signal as 128 + signal.
  if (r.exit_code > 128) r.signal = r.exit_code - 128;
  r.err = rehab::testing::read_all(err);
  return r;
}

TEST_F(PlanFiles, TheConsoleRefusesThemWithOneLine) {
  // A patient and a device, so that the plan is what the clinic would look at.
  ASSERT_EQ(console(dir_, "patients add --id P-1").exit_code, 0);
  ASSERT_EQ(console(dir_, "devices add --device-id ulrr-1 --model ulrr").exit_code, 0);
  const std::string big = write("big.json", with_1e400());
  const std::string bad = write("bad.json", with_bad_utf8());
  for (const std::string& p : {big, bad}) {
    const ConsoleRun r = console(dir_, "validate --patient P-1 --device-id ulrr-1 --file " + p);
    EXPECT_EQ(r.signal, 0) << p << ": " << r.err;
    EXPECT_EQ(r.exit_code, 6) << p << ": " << r.err;
    EXPECT_THAT(r.err, ::testing::StartsWith("rehab-console: error: plan file " + p + ": "));
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
  const ConsoleRun huge = console(dir_, "prescribe --patient P-1 --device-id ulrr-1 --file " +
                                     write("huge.json", std::string(300 * 1024, ' ')));
  EXPECT_EQ(huge.exit_code, 8) << huge.err;
  EXPECT_THAT(huge.err, HasSubstr("is larger than 262144 bytes"));
}

}  // namespace
}  // namespace rehab::console
