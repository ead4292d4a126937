// TOML configurations of the device (rehab::config): over-deep, oversized and
// non-UTF-8 files are refused with the file, line and column, before toml++
// builds (and recursively destroys) their tables.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <unistd.h>

#include <fstream>
#include <string>

#include "device/core/document_limits.hpp"
#include "device/hardware/config_reader.hpp"
#include "tests/support/temp_dir.hpp"

namespace rehab::hardware {
namespace {

using ::testing::HasSubstr;

std::string deep_dotted(std::size_t parts) {
  std::string s = "[sim]\nmass = 1.0\n";
  for (std::size_t i = 0; i < parts; ++i) s += i ? ".a" : "a";
  return s + " = 1\n";
}

TEST(ConfigLimits, OverDeepTomlIsRefusedWithItsLine) {
  // Before the limits this overflowed the stack in toml++ (SIGSEGV).
  auto r = ConfigFile::parse(deep_dotted(100000), "dev.toml");
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, ::testing::StartsWith("dev.toml: line 3, column 1 (sim.a.a.a."));
  EXPECT_THAT(r.error().message, HasSubstr("nested deeper than 16 levels"));
  r = ConfigFile::parse("x = " + std::string(100000, '[') + std::string(100000, ']') + "\n", "dev.toml");
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("dev.toml: line 1, column 20 (x[0][0]"));
  EXPECT_TRUE(ConfigFile::parse(deep_dotted(10), "dev.toml"));
}

TEST(ConfigLimits, OversizedAndNonUtf8FilesAreRefused) {
  rehab::testing::TempDir dir("rehab-config-limits");
  const std::string big = dir.file("big.toml");
  { std::ofstream(big) << "[sim]\n"; }
  ASSERT_EQ(::truncate(big.c_str(), static_cast<off_t>(doc::kConfigFile.max_bytes + 1)), 0);
  auto r = ConfigFile::open(big);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message, "configuration file " + big + " is larger than 1048576 bytes");

  const std::string bad = dir.file("bad.toml");
  { std::ofstream(bad, std::ios::binary) << "[sim]\nname = \"r\xC3\x28\"\n"; }
  r = ConfigFile::open(bad);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message, bad + ": line 2, column 10 (sim.name): invalid UTF-8 (byte 0xC3)");
}

}  // namespace
}  // namespace rehab::hardware
