// Where the DDS profiles come from when nothing names them: the copy
// installed beside the executable (<dir of the executable>/../share/rehablink;
// in the build tree build/share/rehablink), never a source-tree path compiled
// into the binary.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "device/core/data_dir.hpp"
#include "device/dds/dds.hpp"

namespace {

namespace fs = std::filesystem;

TEST(DdsProfiles, DefaultIsTheCopyBesideTheExecutable) {
  ::unsetenv("REHAB_DDS_PROFILES");
  const fs::path exe = fs::read_symlink("/proc/self/exe");
  const fs::path expected = exe.parent_path().parent_path() / "share" / "rehablink" / "rehab_profiles.xml";
  EXPECT_EQ(rehab::installed_data_dir(), (exe.parent_path().parent_path() / "share" / "rehablink").string());
  EXPECT_EQ(rehab::dds::default_profiles_file(), expected.string());
  EXPECT_TRUE(fs::is_regular_file(expected));
}

TEST(DdsProfiles, EnvironmentOverrides) {
  ::setenv("REHAB_DDS_PROFILES", "/elsewhere/profiles.xml", 1);
  EXPECT_EQ(rehab::dds::default_profiles_file(), "/elsewhere/profiles.xml");
  ::unsetenv("REHAB_DDS_PROFILES");
}

TEST(DdsProfiles, MissingDataFileIsEmpty) {
  EXPECT_EQ(rehab::installed_data_file("no-such-file.xml"), "");
}

// The binary (rehab::dds is linked in statically) holds no path into the
// source tree: an installed binary must not depend on where it was built.
TEST(DdsProfiles, NoSourceTreePathInTheBinary) {
  const char* src = std::getenv("REHAB_SOURCE_DIR");  // set by ctest (rehab_test)
  if (src == nullptr || *src == '\0') GTEST_SKIP() << "REHAB_SOURCE_DIR not set (run through ctest)";
  std::ifstream f("/proc/self/exe", std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  ASSERT_FALSE(bytes.empty());
  const std::string profiles = std::string(src) + "/deploy/dds/rehab_profiles.xml";
  EXPECT_EQ(bytes.find(profiles), std::string::npos) << profiles << " is compiled into the binary";
}

}  // namespace
