// The API's route table itself: every route is reachable (no earlier
// pattern takes its paths), no method is listed twice for one pattern, and
// only health and login are open.
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "clinic/api/routes.hpp"

using namespace rehab::clinic;

namespace {

std::string text(const std::vector<std::string_view>& pattern) {
  std::string s;
  for (auto p : pattern) s += "/" + std::string(p);
  return s;
}

TEST(ClinicRoutes, EveryRouteIsReachable) {
  for (const Route& r : api_routes()) {
    // A concrete path of the pattern: its "*" segments as an id.
    std::vector<std::string> seg;
    for (auto p : r.pattern) seg.emplace_back(p == "*" ? "X-1" : std::string(p));
    const Route* first = nullptr;
    for (const Route& q : api_routes())
      if (matches(q.pattern, seg)) {
        first = &q;
        break;
      }
    ASSERT_NE(first, nullptr) << text(r.pattern);
    EXPECT_EQ(first->pattern, r.pattern) << text(r.pattern) << " is taken by " << text(first->pattern);
  }
}

TEST(ClinicRoutes, OneHandlerPerMethodAndPattern) {
  std::set<std::pair<std::string, std::string>> seen;
  for (const Route& r : api_routes()) {
    EXPECT_TRUE(seen.emplace(std::string(r.method), text(r.pattern)).second) << r.method << " " << text(r.pattern);
    ASSERT_FALSE(r.pattern.empty());
    EXPECT_EQ(r.pattern.front(), "api");
    EXPECT_NE(r.handler, nullptr);
  }
}

TEST(ClinicRoutes, OnlyHealthAndLoginAreOpen) {
  std::set<std::string> open;
  for (const Route& r : api_routes())
    if (r.auth == RouteAuth::kOpen) open.insert(std::string(r.method) + " " + text(r.pattern));
  EXPECT_EQ(open, (std::set<std::string>{"GET /api/health", "POST /api/login"}));
}

TEST(ClinicRoutes, StarMatchesOneSegmentLiteralsMatchExactly) {
  EXPECT_TRUE(matches({"api", "patients", "*"}, {"api", "patients", "P-1"}));
  EXPECT_FALSE(matches({"api", "patients", "*"}, {"api", "patients"}));
  EXPECT_FALSE(matches({"api", "patients", "*"}, {"api", "patients", "P-1", "identity"}));
  EXPECT_FALSE(matches({"api", "patients"}, {"api", "Patients"}));
}

}  // namespace
