// End-to-end checks with external readers (label e2e, not unit):
//  - the exported MCAP file read back with the npm MCAP reader @mcap/core;
//  - the HTML reports rendered in headless Chromium (Debian package) via
//    playwright-core, every plot present and drawn.
// The npm packages live in <build>/npm (installed at build time by
// npm-setup.sh, or here if missing). Without npm or the registry these tests
// fail with the setup script's message: they never pass silently.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <cstdlib>

#include <nlohmann/json.hpp>

#include "clinic/review/review.hpp"
#include "fixture.hpp"

using namespace rehab;
using namespace rehab::review;
using namespace rehab::review::test;
using nlohmann::json;

namespace {

std::string env(const char* name) {
  const char* v = std::getenv(name);
  return v ? v : "";
}

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

struct Outcome {
  int code = -1;
  std::string out;
};

Outcome sh(const std::string& cmd) {
  Outcome r;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf{};
  std::size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

class E2e : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string src = env("REHAB_SOURCE_DIR"), bin = env("REHAB_BINARY_DIR");
    ASSERT_FALSE(src.empty() || bin.empty()) << "run through ctest (REHAB_SOURCE_DIR / REHAB_BINARY_DIR unset)";
    scripts_ = src + "/tests/clinic/review";
    npm_ = bin + "/npm";
    auto setup = sh(quote(scripts_ + "/npm-setup.sh") + " " + quote(npm_));
    ASSERT_EQ(setup.code, 0) << "npm packages for the e2e tests are not available:\n" << setup.out;
    node_modules_ = npm_ + "/node_modules";
    db_ = dir_.file("site.db");
    build_fixture(db_);
    recording::SqliteOptions o;
    o.read_only = true;
    auto s = recording::SqliteStore::open(db_, o);
    ASSERT_TRUE(s) << s.error().message;
    store_ = std::move(*s);
  }
  json node(const std::string& script, const std::string& args) {
    auto r = sh("node " + quote(scripts_ + "/" + script) + " " + quote(node_modules_) + " " + args);
    EXPECT_EQ(r.code, 0) << r.out;
    try {
      return json::parse(r.out);
    } catch (const std::exception& e) {
      ADD_FAILURE() << "not JSON: " << e.what() << "\n" << r.out;
      return {};
    }
  }
  TempDir dir_;
  std::string scripts_, npm_, node_modules_, db_;
  std::unique_ptr<recording::SqliteStore> store_;
};

}  // namespace

// The MCAP export read with @mcap/core (zstd chunks, summary, CRCs), every
// message decoded by Foxglove's OMG IDL / CDR reader from the schema in the
// file, the Foxglove channels also with @foxglove/schemas' own definitions,
// and every /state message's joint positions compared with the CSV export.
TEST_F(E2e, McapExportDecodesWithFoxglovesReadersAndMatchesTheCsv) {
  for (const char* id : {"S-200", "S-100"}) {  // SPINDLE (with a fault and a gap), ULRR
    auto s = resolve_session(*store_, id);
    ASSERT_TRUE(s);
    const auto file = dir_.file(std::string(id) + ".mcap"), csv = dir_.file(std::string(id) + ".csv");
    auto n = export_mcap(*store_, *s, file);
    ASSERT_TRUE(n) << n.error().message;
    auto rows = export_csv(*store_, *s, csv);
    ASSERT_TRUE(rows) << rows.error().message;
    const json j = node("read_mcap.cjs", quote(file) + " " + quote(csv));
    ASSERT_FALSE(j.is_null());
    EXPECT_EQ(j["messages"].get<std::uint64_t>(), *n) << id;
    EXPECT_EQ(j["streamed"].get<std::uint64_t>(), *n);
    EXPECT_TRUE(j["footer"].get<bool>());
    EXPECT_TRUE(j["done"].get<bool>());
    EXPECT_TRUE(j["ordered"].get<bool>());
    EXPECT_GE(j["chunks"].get<int>(), 1);
    EXPECT_EQ(j["compressions"], json::array({"zstd"}));
    EXPECT_EQ(j["statistics"]["messageCount"], std::to_string(*n));
    EXPECT_EQ(j["decodeErrors"], 0);
    EXPECT_EQ(j["foxgloveMismatches"], 0) << "Foxglove's own definitions decode the same values";
    EXPECT_EQ(j["foxgloveShapesAgree"]["foxglove::FrameTransform"], true) << j["foxgloveShapesAgree"].dump();
    EXPECT_EQ(j["foxgloveShapesAgree"]["foxglove::Log"], true) << j["foxgloveShapesAgree"].dump();
    EXPECT_EQ(j["csvRows"].get<std::uint64_t>(), *rows);
    EXPECT_EQ(j["compared"].get<std::uint64_t>(), *rows) << j["firstMismatch"].dump();
    EXPECT_EQ(j["csvMismatches"], 0) << j["firstMismatch"].dump();
    const auto& t = j["topics"];
    for (const char* topic : {"/state", "/events", "/tf", "/log"}) {
      EXPECT_EQ(t[topic]["encoding"], "cdr") << topic;
      EXPECT_EQ(t[topic]["schemaEncoding"], "omgidl") << topic;
      EXPECT_EQ(t[topic]["metadata"]["session_id"], id) << topic;
    }
    EXPECT_EQ(t["/state"]["schema"], "rehab::msg::DeviceState");
    EXPECT_EQ(t["/events"]["schema"], "rehab::msg::SessionEvent");
    EXPECT_EQ(t["/tf"]["schema"], "foxglove::FrameTransform");
    EXPECT_EQ(t["/log"]["schema"], "foxglove::Log");
    EXPECT_EQ(t["/state"]["count"].get<std::uint64_t>(), *rows);
    EXPECT_EQ(t["/tf"]["count"].get<std::uint64_t>(), *rows);
    const auto& first = j["first"];
    EXPECT_EQ(first["/tf"]["parent_frame_id"], "base");
    EXPECT_EQ(first["/tf"]["child_frame_id"], "handle");
    EXPECT_EQ(first["/events"]["kind"], 0) << "SESSION_EVENT_START";
    EXPECT_EQ(first["/log"]["level"], 2) << "INFO";
    if (std::string(id) == "S-200") {
      EXPECT_EQ(t["/faults"]["schema"], "rehab::msg::FaultEvent");
      EXPECT_EQ(t["/gaps"]["schema"], "rehab::msg::SequenceGap");
      EXPECT_EQ(t["/faults"]["count"], 1);
      EXPECT_EQ(t["/gaps"]["count"], 1);
      EXPECT_EQ(t["/log"]["count"], 8) << "6 events, the fault, the gap";
      EXPECT_EQ(first["/faults"]["message"], "handle force 42 N > 40 N");
      EXPECT_EQ(first["/gaps"]["count"], "25");
      // SPINDLE: a unit quaternion that moves; ULRR: the handle position.
      const auto& q = first["/tf"]["rotation"];
      const double norm = q["x"].get<double>() * q["x"].get<double>() + q["y"].get<double>() * q["y"].get<double>() +
                          q["z"].get<double>() * q["z"].get<double>() + q["w"].get<double>() * q["w"].get<double>();
      EXPECT_NEAR(norm, 1.0, 1e-12);
      EXPECT_NE(j["last"]["/tf"]["rotation"].dump(), q.dump());
    } else {
      EXPECT_EQ(first["/tf"]["rotation"]["w"], 1.0);
      EXPECT_NE(j["last"]["/tf"]["translation"].dump(), first["/tf"]["translation"].dump());
    }
  }
}

TEST_F(E2e, ReportsRenderInHeadlessChromium) {
  auto s = resolve_session(*store_, "S-100");
  ASSERT_TRUE(s);
  const auto session_html = dir_.file("s100.html"), patient_html = dir_.file("p001.html");
  ASSERT_TRUE(report_session(*store_, *s, session_html));
  ASSERT_TRUE(report_patient(*store_, "P-001", patient_html));
  const std::string shots = env("REHAB_BINARY_DIR") + "/tests";
  const json a = node("render_report.cjs", quote(session_html) + " " + quote(shots + "/report-session.png"));
  ASSERT_FALSE(a.is_null());
  EXPECT_TRUE(a["external"].empty()) << a["external"].dump();
  EXPECT_TRUE(a["errors"].empty()) << a["errors"].dump();
  std::map<std::string, json> plots;
  for (const auto& p : a["plots"]) plots[p["id"].get<std::string>()] = p;
  for (const char* id : {"path-xy", "joint-angles", "joint-linear", "interaction-force", "rom"}) {
    ASSERT_TRUE(plots.count(id)) << id;
    EXPECT_GT(plots[id]["width"].get<double>(), 300) << id;
    EXPECT_GT(plots[id]["height"].get<double>(), 150) << id;
    EXPECT_GT(plots[id]["points"].get<int>(), 0) << id;
  }
  // Reference and actual paths drawn with visible length; ~ a circle of 100 mm radius.
  ASSERT_EQ(plots["path-xy"]["series"].size(), 2u);
  for (const auto& sr : plots["path-xy"]["series"]) EXPECT_GT(sr["length"].get<double>(), 500) << sr.dump();
  EXPECT_EQ(plots["joint-angles"]["series"].size(), 2u);  // the ULRR's two revolute joints (deg)
  EXPECT_EQ(plots["joint-linear"]["series"].size(), 1u);  // and its linear one (mm), on an axis of its own
  EXPECT_EQ(plots["interaction-force"]["series"].size(), 4u);
  EXPECT_LE(a["print"]["widest"].get<double>(), 703.5) << "printed on A4: " << a["print"].dump();
  EXPECT_LE(a["print"]["scrollWidth"].get<double>(), 703) << "printed on A4: " << a["print"].dump();
  ASSERT_EQ(plots["rom"]["bars"].size(), 3u);
  EXPECT_GT(plots["rom"]["bars"][0].get<double>(), 50);  // x ROM 200 mm, the tallest bar

  const json b = node("render_report.cjs", quote(patient_html) + " " + quote(shots + "/report-patient.png"));
  ASSERT_FALSE(b.is_null());
  EXPECT_TRUE(b["external"].empty());
  std::map<std::string, json> trends;
  for (const auto& p : b["plots"]) trends[p["id"].get<std::string>()] = p;
  for (const char* id : {"trend-tracking", "trend-rom", "trend-smoothness", "trend-repetitions"}) {
    ASSERT_TRUE(trends.count(id)) << id;
    EXPECT_GT(trends[id]["points"].get<int>(), 0) << id;
    for (const auto& sr : trends[id]["series"]) EXPECT_GT(sr["length"].get<double>(), 10) << id << sr.dump();
  }
}

TEST_F(E2e, SpindleReportRendersTheOrientationAndTorques) {
  auto s = resolve_session(*store_, "S-200");
  ASSERT_TRUE(s);
  const auto html = dir_.file("s200.html");
  ASSERT_TRUE(report_session(*store_, *s, html));
  const json a = node("render_report.cjs", quote(html) + " " + quote(env("REHAB_BINARY_DIR") + "/tests/report-spindle.png"));
  ASSERT_FALSE(a.is_null());
  EXPECT_TRUE(a["errors"].empty()) << a["errors"].dump();
  std::map<std::string, json> plots;
  for (const auto& p : a["plots"]) plots[p["id"].get<std::string>()] = p;
  for (const char* id : {"handle-orientation", "joint-angles", "interaction-torque", "rom"}) {
    ASSERT_TRUE(plots.count(id)) << id;
    EXPECT_GT(plots[id]["points"].get<int>(), 0) << id;
    for (const auto& sr : plots[id]["series"]) EXPECT_GT(sr["length"].get<double>(), 10) << id << sr.dump();
  }
  EXPECT_EQ(plots["interaction-torque"]["series"].size(), 4u);
  EXPECT_EQ(plots["joint-angles"]["series"].size(), 3u);
  EXPECT_FALSE(plots.count("path-xy"));
  EXPECT_FALSE(plots.count("interaction-force"));
  // Printed on A4 every plot and table fits the page's width (703 CSS px).
  EXPECT_LE(a["print"]["widest"].get<double>(), 703.5) << a["print"].dump();
  EXPECT_LE(a["print"]["scrollWidth"].get<double>(), 703) << a["print"].dump();
}
