// The default database paths (device/core/paths.hpp) are the ones the shipped
// units pass and tmpfiles.d creates: one set for the tools and the services.
#include "device/core/paths.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>

namespace {

std::string source_file(const std::string& rel) {
  const char* root = std::getenv("REHAB_SOURCE_DIR");
  if (root == nullptr) return {};
  std::ifstream in(std::string(root) + "/" + rel);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(Paths, UnitsAndTmpfilesUseTheSharedDefaults) {
  const std::string clinic = source_file("deploy/systemd/rehab-clinic.service");
  const std::string recorder = source_file("deploy/systemd/rehab-recorder.service");
  const std::string tmpfiles = source_file("deploy/systemd/rehablink.tmpfiles");
  ASSERT_FALSE(clinic.empty()) << "REHAB_SOURCE_DIR must name the source tree";
  const std::string clinic_db(rehab::paths::kClinicDatabase), site_db(rehab::paths::kSiteDatabase);
  EXPECT_NE(clinic.find("--db " + clinic_db + " "), std::string::npos) << clinic_db;
  EXPECT_NE(clinic.find("--site-db " + site_db + " "), std::string::npos) << site_db;
  EXPECT_NE(recorder.find("--db " + site_db + " "), std::string::npos) << site_db;
  EXPECT_NE(tmpfiles.find("f " + site_db + " 0640 rehablink rehablink-therapists"), std::string::npos);
}

TEST(Paths, DataDirOverridesBoth) {
  ::setenv("REHAB_DATA_DIR", "/srv/rehab", 1);
  EXPECT_EQ(rehab::paths::clinic_database(), "/srv/rehab/clinic.db");
  EXPECT_EQ(rehab::paths::site_database(), "/srv/rehab/site.db");
  ::setenv("REHAB_DATA_DIR", "", 1);
  EXPECT_EQ(rehab::paths::clinic_database(), rehab::paths::kClinicDatabase);
  ::unsetenv("REHAB_DATA_DIR");
  EXPECT_EQ(rehab::paths::site_database(), rehab::paths::kSiteDatabase);
}

}  // namespace
