#include "device/core/version.hpp"

#include <gtest/gtest.h>

#include <regex>
#include <string>

namespace {

using rehab::version::fastdds_version_of;

TEST(FastDdsVersion, PatchedPrefixNamesTheSeries) {
  EXPECT_EQ(fastdds_version_of("/opt/rehablink/fastdds-2.9.1+rehab.2/lib/libfastrtps.so.2.9.1"), "2.9.1+rehab.2");
  // The innermost prefix wins over a directory above it that happens to match.
  EXPECT_EQ(fastdds_version_of("/srv/fastdds-old/fastdds-2.9.1+rehab.3/lib/libfastrtps.so.2.9.1"), "2.9.1+rehab.3");
}

TEST(FastDdsVersion, OtherwiseTheLibraryFileVersion) {
  EXPECT_EQ(fastdds_version_of("/usr/lib/x86_64-linux-gnu/libfastrtps.so.2.9.1"), "2.9.1");
  EXPECT_EQ(fastdds_version_of("/usr/lib/libfastrtps.so"), "libfastrtps.so");
}

TEST(VersionLine, NamesToolVersionCommitAndFastDds) {
  const std::string l = rehab::version::line("rehab-x");
  EXPECT_TRUE(std::regex_match(l, std::regex(R"(rehab-x \d+\.\d+\.\d+ \(git ([0-9a-f]{7,}(-dirty)?|unknown), Fast DDS [^)]+\))")))
      << l;
  EXPECT_EQ(l.substr(8, std::string(rehab::version::project()).size()), rehab::version::project());
  // This test links no DDS: the line must not claim a library it has not loaded.
  EXPECT_NE(l.find("Fast DDS not loaded"), std::string::npos) << l;
}

}  // namespace
