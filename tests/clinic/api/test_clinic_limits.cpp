// Hostile plan texts through the clinic's API (ApiRouter::handle, no HTTP):
// nested 100000 levels deep, numbers beyond double range. Each is refused
// with 422 and a field error naming where, the process survives, and the
// prescription already stored is unchanged. And rehab-clinic's own
// configuration file, over-deep or not UTF-8.
#include <sys/wait.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "clinic/prescription/sqlite_store.hpp"
#include "clinic/api/api.hpp"
#include "tests/support/temp_dir.hpp"

namespace rehab::clinic {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;

class ApiLimits : public ::testing::Test {
 protected:
  void SetUp() override {
    auto store = rx::SqliteClinicStore::open(dir_.file("clinic.db"));
    ASSERT_TRUE(store) << store.error().message;
    CoreOptions o;
    o.hash_cost = HashCost::kMinimum;
    core_ = std::make_unique<ClinicCore>(std::move(*store), o);
    Principal local;
    local.local_user = "test";
    router_ = std::make_unique<ApiRouter>(*core_, local);
    ASSERT_EQ(post("/api/patients", {{"id", "P-1"}, {"alias", "a"}}).status, 201);
    ASSERT_EQ(post("/api/devices", {{"id", "ulrr-1"}, {"model", "ulrr"}}).status, 201);
  }
  HttpResponse call(const std::string& method, const std::string& path, const std::string& body) {
    HttpRequest r;
    r.method = method;
    r.path = path;
    r.body = body;
    if (!body.empty()) r.content_type = "application/json";
    r.remote = "test";
    return router_->handle(r);
  }
  HttpResponse post(const std::string& path, const json& body) { return call("POST", path, body.dump()); }
  static json parsed(const HttpResponse& r) { return json::parse(r.body); }
  json plan_request(const std::string& text, const std::string& format) {
    return {{"patient_id", "P-1"}, {"device_id", "ulrr-1"}, {"plan_text", text}, {"plan_format", format}};
  }
  static std::string shipped_plan() {
    const char* src = std::getenv("REHAB_SOURCE_DIR");
    return rehab::testing::read_all(std::string(src ? src : REHAB_TEST_SOURCE_DIR) + "/deploy/clinic/plans/ulrr-short.json");
  }

  rehab::testing::TempDir dir_{"rehab-clinic-limits"};
  std::unique_ptr<ClinicCore> core_;
  std::unique_ptr<ApiRouter> router_;
};

std::string deep_json_plan(std::size_t depth) {
  return "{\"limits\": " + std::string(depth, '[') + std::string(depth, ']') + "}";
}
std::string deep_toml_plan(std::size_t parts) {
  std::string s = "model = \"ulrr\"\n";
  for (std::size_t i = 0; i < parts; ++i) s += i ? ".a" : "a";
  return s + " = 1\n";
}

// Before the limits: the parsed plan was copied into the response by
// recursion and the process died of a stack overflow (SIGSEGV).
TEST_F(ApiLimits, DeepJsonPlanTextIsRefusedByPlansParse) {
  auto r = post("/api/plans/parse", {{"plan_text", deep_json_plan(100000)}, {"plan_format", "json"}});
  ASSERT_EQ(r.status, 422) << r.body;
  const json e = parsed(r)["error"];
  EXPECT_THAT(e["message"].get<std::string>(), HasSubstr("nested deeper than 16 levels"));
  ASSERT_EQ(e["fields"].size(), 1u);
  EXPECT_THAT(e["fields"][0]["path"].get<std::string>(), ::testing::StartsWith("limits[0][0]"));
  EXPECT_THAT(e["fields"][0]["message"].get<std::string>(), HasSubstr("line 1, column 27"));
}

// Before: toml++ built 100000 nested tables and their destruction overflowed the stack.
TEST_F(ApiLimits, DeepTomlPlanTextIsRefusedByValidate) {
  for (const char* route : {"/api/prescriptions/validate", "/api/plans/parse"}) {
    json req = plan_request(deep_toml_plan(100000), "toml");
    if (std::string(route) == "/api/plans/parse") req = {{"plan_text", req["plan_text"]}, {"plan_format", "toml"}};
    auto r = post(route, req);
    ASSERT_EQ(r.status, 422) << route << ": " << r.body;
    EXPECT_THAT(parsed(r)["error"]["fields"][0]["message"].get<std::string>(),
                HasSubstr("line 2, column 1: nested deeper than 16 levels"))
        << route;
  }
}

// Before the body limit: a plan object nested 100000 deep in the request
// body itself was copied by recursion (r.plan = *p) and the process died of
// a stack overflow; the top-level depth check saw only the parsed tree.
TEST_F(ApiLimits, DeepEmbeddedPlanObjectIsRefusedBeforeParsing) {
  const std::string body = "{\"patient_id\": \"P-1\", \"device_id\": \"ulrr-1\", \"plan\": " + deep_json_plan(100000) + "}";
  for (const char* route : {"/api/prescriptions/validate", "/api/prescriptions"}) {
    auto r = call("POST", route, body);
    ASSERT_EQ(r.status, 400) << route << ": " << r.body.substr(0, 300);
    EXPECT_THAT(parsed(r)["error"]["message"].get<std::string>(), HasSubstr("nested deeper than 32 levels")) << route;
  }
  // Nothing was stored by the refused prescription.
  auto list = call("GET", "/api/prescriptions", "");
  ASSERT_EQ(list.status, 200);
  EXPECT_TRUE(parsed(list)["prescriptions"].empty());
}

// Before: nlohmann threw out_of_range (not a parse_error) out of handle().
TEST_F(ApiLimits, NumberBeyondDoubleRangeIsRefusedAndTheStoredVersionKept) {
  auto first = post("/api/prescriptions", plan_request(shipped_plan(), "json"));
  ASSERT_EQ(first.status, 201) << first.body;
  const json v1 = parsed(first)["prescription"];
  const std::string id = v1["id"];

  std::string bad = shipped_plan();
  const auto at = bad.find("\"speed_mm_s\": 100");
  ASSERT_NE(at, std::string::npos);
  bad.replace(at, 17, "\"speed_mm_s\": 1e400");
  json req = plan_request(bad, "json");
  req["prescription_id"] = id;
  req["base_version"] = 1;
  for (const char* route : {"/api/prescriptions/validate", "/api/prescriptions"}) {
    auto r = post(route, req);
    ASSERT_EQ(r.status, 422) << route << ": " << r.body;
    const json f = parsed(r)["error"]["fields"];
    ASSERT_EQ(f.size(), 1u);
    EXPECT_EQ(f[0]["path"], "blocks[0].speed_mm_s");
    EXPECT_THAT(f[0]["message"].get<std::string>(), HasSubstr("the number 1e400 is outside the range of a double"));
  }
  const auto now = call("GET", "/api/prescriptions/" + id, "");
  ASSERT_EQ(now.status, 200);
  EXPECT_EQ(parsed(now)["version"], 1);
  EXPECT_EQ(parsed(now)["source_text"], shipped_plan());
}

// rehab-clinic's own TOML configuration: over-deep (it overflowed the stack
// in toml++ before) and not UTF-8, refused with exit 64 (usage) and one line.
TEST(ClinicConfig, OverDeepAndNonUtf8ConfigurationsAreRefused) {
  rehab::testing::TempDir dir("rehab-clinic-config");
  std::string deep = "[http]\nport = 0\n";
  for (int i = 0; i < 100000; ++i) deep += i ? ".a" : "a";
  const std::string cases[][2] = {
      {deep + " = 1\n", "line 3, column 1 (http.a.a.a."},
      {"[database]\npath = \"c\xFF.db\"\n", "line 2, column 10 (database.path): invalid UTF-8 (byte 0xFF)"}};
  for (const auto& [text, want] : cases) {
    const std::string cfg = dir.file("clinic.toml");
    { std::ofstream(cfg, std::ios::binary) << text; }
    const std::string err = dir.file("err");
    const int st = std::system((std::string(REHAB_CLINIC_BIN) + " --config " + cfg + " --dds off 2>" + err).c_str());
    ASSERT_TRUE(WIFEXITED(st)) << want;
    EXPECT_EQ(WEXITSTATUS(st), 64) << want;
    const std::string out = rehab::testing::read_all(err);
    EXPECT_THAT(out, ::testing::HasSubstr("rehab-clinic: error: config " + cfg + ": " + want)) << out;
    EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;
  }
}

}  // namespace
}  // namespace rehab::clinic
