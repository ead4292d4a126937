// PostgreSQL targets: site parameter, password redaction (no server needed).
#include <gtest/gtest.h>

#include "clinic/pgsql/uri.hpp"

using namespace rehab::pgsql;

TEST(PgUri, RecognisesTheLibpqSchemesOnly) {
  EXPECT_TRUE(is_postgres_uri("postgresql://h/db"));
  EXPECT_TRUE(is_postgres_uri("postgres://h/db"));
  EXPECT_FALSE(is_postgres_uri("/var/lib/rehablink/site.db"));
  EXPECT_FALSE(is_postgres_uri("postgresql:/x"));
}

TEST(PgUri, RedactsPasswords) {
  EXPECT_EQ(redact_uri("postgresql://rehab:s3cret@db.clinic:5432/rehab"), "postgresql://rehab:***@db.clinic:5432/rehab");
  EXPECT_EQ(redact_uri("postgresql://rehab@db/rehab?password=s3cret&sslmode=require"),
            "postgresql://rehab@db/rehab?password=***&sslmode=require");
  EXPECT_EQ(redact_uri("postgresql://db/rehab"), "postgresql://db/rehab");
  EXPECT_EQ(redact_uri("postgresql://u:p%40ss@h/db"), "postgresql://u:***@h/db");
}

TEST(PgUri, SiteIsSplitOffAndChecked) {
  auto t = parse_target("postgresql://u:pw@h/db?sslmode=require&site=north-1&connect_timeout=5");
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_EQ(t->site, "north-1");
  EXPECT_EQ(t->conninfo, "postgresql://u:pw@h/db?sslmode=require&connect_timeout=5");
  EXPECT_EQ(t->shown.find("pw"), std::string::npos);
  auto d = parse_target("postgresql://h/db");
  ASSERT_TRUE(d);
  EXPECT_EQ(d->site, kDefaultSite);
  auto only = parse_target("postgresql://h/db?site=a");
  ASSERT_TRUE(only);
  EXPECT_EQ(only->conninfo, "postgresql://h/db");
  auto bad = parse_target("postgresql://u:pw@h/db?site=a%20b");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("site 'a%20b'"), std::string::npos);
  EXPECT_EQ(bad.error().message.find("pw"), std::string::npos);
  EXPECT_FALSE(parse_target("/tmp/site.db"));
}
