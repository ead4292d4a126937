// device/core/file_mode.hpp: exact modes whatever the umask, no symlink
// followed, nothing existing truncated; "other" bits removed; the warning
// on a secret file readable by every user.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fstream>
#include <string>

#include "device/core/file_mode.hpp"
#include "tests/support/file_modes.hpp"
#include "tests/support/temp_dir.hpp"

namespace {

using rehab::testing::mode_of;
namespace files = rehab::files;

std::string read(const std::string& p) {
  std::ifstream f(p);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

TEST(FileMode, CreatePrivateIgnoresAPermissiveUmask) {
  rehab::testing::TempDir d("rehab-file-mode");
  rehab::testing::ScopedUmask mask(0);
  auto made = files::create_private(d.file("a"));
  ASSERT_TRUE(made) << made.error().message;
  EXPECT_TRUE(*made);
  EXPECT_EQ(mode_of(d.file("a")), 0600);
  auto group = files::create_private(d.file("b"), 0640);
  ASSERT_TRUE(group);
  EXPECT_EQ(mode_of(d.file("b")), 0640);
}

TEST(FileMode, CreatePrivateNeverTruncatesOrFollowsWhatExists) {
  rehab::testing::TempDir d("rehab-file-mode");
  { std::ofstream(d.file("data")) << "kept"; }
  ::chmod(d.file("data").c_str(), 0644);
  auto again = files::create_private(d.file("data"));
  ASSERT_TRUE(again);
  EXPECT_FALSE(*again);
  EXPECT_EQ(read(d.file("data")), "kept");
  EXPECT_EQ(mode_of(d.file("data")), 0644);  // restrict_mode's job, not create's
  // A symlink planted where the file goes is not followed.
  ASSERT_EQ(::symlink(d.file("elsewhere").c_str(), d.file("link").c_str()), 0);
  auto link = files::create_private(d.file("link"));
  ASSERT_TRUE(link);
  EXPECT_FALSE(*link);
  EXPECT_EQ(mode_of(d.file("elsewhere")), -1);
  // A missing directory is an error that names the path.
  auto bad = files::create_private(d.file("no/such/dir"));
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("no/such/dir"), std::string::npos);
}

TEST(FileMode, RestrictModeClearsOtherBitsOnly) {
  rehab::testing::TempDir d("rehab-file-mode");
  { std::ofstream(d.file("db")) << "x"; }
  ::chmod(d.file("db").c_str(), 0666);
  auto old = files::restrict_mode(d.file("db"));
  ASSERT_TRUE(old);
  ASSERT_TRUE(old->has_value());
  EXPECT_EQ(**old, 0666u);
  EXPECT_EQ(mode_of(d.file("db")), 0660);
  auto none = files::restrict_mode(d.file("db"));
  ASSERT_TRUE(none);
  EXPECT_FALSE(none->has_value());
  auto absent = files::restrict_mode(d.file("absent"));
  ASSERT_TRUE(absent);
  EXPECT_FALSE(absent->has_value());
}

TEST(FileMode, PrepareDatabaseCreatesPrivateAndRestrictsItsCompanions) {
  rehab::testing::TempDir d("rehab-file-mode");
  rehab::testing::ScopedUmask mask(0);
  const auto db = d.file("site.db");
  auto fresh = files::prepare_private_database(db);
  ASSERT_TRUE(fresh);
  EXPECT_TRUE(fresh->empty());
  EXPECT_EQ(mode_of(db), 0600);
  ::chmod(db.c_str(), 0644);
  { std::ofstream(db + "-wal") << "w"; }
  ::chmod((db + "-wal").c_str(), 0666);
  auto changed = files::prepare_private_database(db);
  ASSERT_TRUE(changed);
  ASSERT_EQ(changed->size(), 2u);
  EXPECT_NE((*changed)[0].find("0644"), std::string::npos) << (*changed)[0];
  EXPECT_EQ(mode_of(db), 0640);
  EXPECT_EQ(mode_of(db + "-wal"), 0660);
}

TEST(FileMode, WarnsOnASecretReadableByEveryUser) {
  rehab::testing::TempDir d("rehab-file-mode");
  { std::ofstream(d.file("pw")) << "secret\n"; }
  ::chmod(d.file("pw").c_str(), 0644);
  const auto w = files::readable_by_others(d.file("pw"));
  EXPECT_NE(w.find("readable by every user (mode 0644)"), std::string::npos) << w;
  ::chmod(d.file("pw").c_str(), 0640);
  EXPECT_EQ(files::readable_by_others(d.file("pw")), "");
  EXPECT_EQ(files::readable_by_others(d.file("absent")), "");
}

}  // namespace
