// rehab::review library: queries, CSV and MCAP export, HTML report.
#include <sys/stat.h>

#include <gtest/gtest.h>

#include <cstring>
#include <functional>
#include <map>
#include <sstream>

#include "clinic/recording/sample_block.hpp"
#include "clinic/review/mcap_messages.hpp"
#include "clinic/review/mcap_writer.hpp"
#include "devicePubSubTypes.h"
#include "clinic/review/review.hpp"
#include "fixture.hpp"
#include "mcap_read.hpp"

using namespace rehab;
using namespace rehab::review;
using namespace rehab::review::test;
using nlohmann::json;

namespace {

// The fixture's ULRR sessions are stored with the ULRR's block policy: task
// positions and references in metres to the nearest 2^-24 m, so a tracking
// error (reference minus position) read back differs by at most two half quanta.
const double kTaskTolerance =
    2 * recording::max_error(recording::sensor_policy(recording::DeviceModel::kUlrr).columns[12]);

class Review : public ::testing::Test {
 protected:
  // One fixture database for the suite (the tests only read it).
  static void SetUpTestSuite() {
    shared_dir_ = new TempDir();
    build_fixture(shared_dir_->file("site.db"));
  }
  static void TearDownTestSuite() {
    delete shared_dir_;
    shared_dir_ = nullptr;
  }
  void SetUp() override {
    path_ = shared_dir_->file("site.db");
    recording::SqliteOptions o;
    o.read_only = true;
    auto s = recording::SqliteStore::open(path_, o);
    ASSERT_TRUE(s) << s.error().message;
    store_ = std::move(*s);
  }
  recording::SessionInfo session(const std::string& spec) {
    auto s = resolve_session(*store_, spec);
    EXPECT_TRUE(s) << (s ? "" : s.error().message);
    return *s;
  }
  static inline TempDir* shared_dir_ = nullptr;
  TempDir dir_;
  std::string path_;
  std::unique_ptr<recording::SqliteStore> store_;
};

std::uint64_t u64(const std::string& b, std::size_t at) {
  std::uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(b[at + static_cast<std::size_t>(i)]);
  return v;
}
std::uint32_t u32(const std::string& b, std::size_t at) {
  std::uint32_t v = 0;
  for (int i = 3; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(b[at + static_cast<std::size_t>(i)]);
  return v;
}

}  // namespace

TEST_F(Review, ResolvesSessionsAndRefusesUnknownOrAmbiguousIds) {
  EXPECT_EQ(session("S-100").record.key.device_id, "ulrr-1");
  auto unknown = resolve_session(*store_, "S-999");
  ASSERT_FALSE(unknown);
  EXPECT_EQ(unknown.error().kind, ErrorKind::kNotFound);
  EXPECT_NE(unknown.error().message.find("S-999"), std::string::npos);
  auto dup = resolve_session(*store_, "S-dup");
  ASSERT_FALSE(dup);
  EXPECT_EQ(dup.error().kind, ErrorKind::kUsage);
  EXPECT_NE(dup.error().message.find("ulrr-2"), std::string::npos) << dup.error().message;
  EXPECT_EQ(session("ulrr-2/S-dup").record.key.device_id, "ulrr-2");
  EXPECT_EQ(resolve_session(*store_, "S-dup", std::string("ulrr-1"))->record.patient_id, "P-003");
}

TEST(ReviewDates, ParsesDatesAndRejectsGarbage) {
  EXPECT_EQ(*parse_date("2025-10-09", false), 1759968000LL * 1'000'000'000);
  EXPECT_EQ(*parse_date("2025-10-09", true), (1759968000LL + 86400) * 1'000'000'000);
  EXPECT_EQ(*parse_date("2025-10-09T08:53:20Z", false), kT0);
  for (const char* bad : {"yesterday", "2025-13-01", "2025-10-09T08:53:20", "2025/10/09", ""}) {
    auto r = parse_date(bad, false);
    ASSERT_FALSE(r) << bad;
    EXPECT_EQ(r.error().kind, ErrorKind::kUsage);
  }
  EXPECT_EQ(format_utc(kT0), "2025-10-09T08:53:20Z");
}

TEST_F(Review, ListsAndFiltersSessions) {
  auto all = list_sessions(*store_, {});
  ASSERT_TRUE(all);
  EXPECT_EQ((*all)["sessions"].size(), 6u);
  recording::SessionFilter f;
  f.patient_id = "P-001";
  f.from_utc_ns = *parse_date("2025-10-10", false);
  auto some = list_sessions(*store_, f);
  ASSERT_EQ((*some)["sessions"].size(), 2u);
  EXPECT_EQ((*some)["sessions"][0]["session_id"], "S-101");
  EXPECT_NE(sessions_text(*some).find("S-102"), std::string::npos);
}

TEST_F(Review, ShowReportsMetricsInSiAndTextInMillimetres) {
  auto j = show_session(*store_, session("S-100"));
  ASSERT_TRUE(j);
  EXPECT_EQ((*j)["metrics_source"], "stored");
  const auto& m = (*j)["metrics"]["session"];
  EXPECT_EQ(m["unit"], "m");
  EXPECT_NEAR(m["tracking_md"][0].get<double>(), 0.004, kTaskTolerance);
  EXPECT_NEAR(m["tracking_rmsd"][0].get<double>(), 0.004, kTaskTolerance);
  EXPECT_NEAR(m["rom"][0].get<double>(), 0.2, 1e-3);
  EXPECT_EQ(m["repetitions"], 2u);  // one per block
  EXPECT_EQ((*j)["metrics"]["blocks"].size(), 2u);
  const std::string text = show_text(*j);
  EXPECT_NE(text.find("MD (mm)"), std::string::npos) << text;
  EXPECT_NE(text.find("x 4.000"), std::string::npos) << text;
  // The last session has no stored summary: computed on the fly, same definitions.
  auto c = show_session(*store_, session("S-102"));
  EXPECT_EQ((*c)["metrics_source"], "computed");
  EXPECT_NEAR((*c)["metrics"]["session"]["tracking_md"][0].get<double>(), 0.001, kTaskTolerance);
}

TEST_F(Review, ShowListsFaultsAndGaps) {
  auto j = show_session(*store_, session("S-200"));
  ASSERT_TRUE(j);
  EXPECT_EQ((*j)["session"]["samples_lost"], 25u);
  ASSERT_EQ((*j)["gaps"].size(), 1u);
  EXPECT_EQ((*j)["gaps"][0]["count"], 25u);
  ASSERT_EQ((*j)["faults"].size(), 1u);
  EXPECT_EQ((*j)["faults"][0]["message"], "handle force 42 N > 40 N");
  EXPECT_EQ((*j)["metrics"]["session"]["unit"], "rad");
  EXPECT_NE(show_text(*j).find("25 sample(s) lost"), std::string::npos);
}

TEST_F(Review, CompareShowsDeltas) {
  auto j = compare_sessions(*store_, session("S-100"), session("S-102"));
  ASSERT_TRUE(j);
  bool found = false;
  for (const auto& r : (*j)["rows"]) {
    if (r["metric"] == "MD x") {
      EXPECT_NEAR(r["delta"].get<double>(), 0.001 - 0.004, 2 * kTaskTolerance);
      found = true;
    }
  }
  EXPECT_TRUE(found);
  EXPECT_NE(compare_text(*j).find("-3.000"), std::string::npos) << compare_text(*j);
  auto mixed = compare_sessions(*store_, session("S-100"), session("S-200"));
  EXPECT_TRUE(mixed->contains("warning"));
}

TEST_F(Review, TrendOrdersSessionsInTime) {
  auto j = patient_trend(*store_, "P-001");
  ASSERT_TRUE(j);
  ASSERT_EQ((*j)["sessions"].size(), 3u);
  double prev = 1.0;
  for (const auto& s : (*j)["sessions"]) {
    const double md = s["metrics"]["tracking_md"][0].get<double>();
    EXPECT_LT(md, prev);
    prev = md;
  }
  auto none = patient_trend(*store_, "P-404");
  ASSERT_FALSE(none);
  EXPECT_EQ(none.error().kind, ErrorKind::kNotFound);
}

TEST_F(Review, CsvExportRoundTripsEveryValue) {
  const auto out = dir_.file("s100.csv");
  auto n = export_csv(*store_, session("S-100"), out);
  ASSERT_TRUE(n) << n.error().message;
  EXPECT_EQ(*n, 4000u);
  std::istringstream in(read_all(out));
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line.rfind("t_utc_ns,t_s,sequence,", 0), 0u);
  EXPECT_NE(line.find("task_position_si_0"), std::string::npos);
  std::vector<recording::StateSample> stored;
  ASSERT_TRUE(store_->for_each_sample({"ulrr-1", "S-100"}, {}, [&](const recording::StateSample& s) {
    stored.push_back(s);
    return true;
  }));
  std::size_t row = 0;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) cells.push_back(c);
    ASSERT_EQ(cells.size(), 10u + 27u + 2u) << line;
    const auto& s = stored[row];
    EXPECT_EQ(std::stoll(cells[0]), s.t_utc_ns);
    EXPECT_EQ(std::stoull(cells[2]), s.sequence);
    // Full precision: values read back bit-identical.
    EXPECT_EQ(std::strtod(cells[10 + 12].c_str(), nullptr), s.task_position_si[0]);
    EXPECT_EQ(std::strtod(cells[10 + 19].c_str(), nullptr), s.task_reference_si[1]);
    EXPECT_EQ(std::strtod(cells[10 + 21].c_str(), nullptr), s.force_N[0]);
    ++row;
  }
  EXPECT_EQ(row, stored.size());
  EXPECT_FALSE(std::filesystem::exists(out + ".partial"));
}

TEST_F(Review, ExportToAnUnwritablePlaceFailsCleanly) {
  auto n = export_csv(*store_, session("S-100"), "/nonexistent-dir/x.csv");
  ASSERT_FALSE(n);
  EXPECT_EQ(n.error().kind, ErrorKind::kOutput);
  auto m = export_mcap(*store_, session("S-100"), "/nonexistent-dir/x.mcap");
  ASSERT_FALSE(m);
  EXPECT_EQ(m.error().kind, ErrorKind::kOutput);
}

TEST(Mcap, Crc32MatchesTheStandardCheckValue) {
  EXPECT_EQ(crc32("123456789", 9), 0xCBF43926u);
  EXPECT_EQ(crc32("", 0), 0u);
  // Incremental equals one-shot.
  EXPECT_EQ(crc32("6789", 4, crc32("12345", 5)), 0xCBF43926u);
}

// Structural check in C++ (the e2e test reads the file with @mcap/core and
// decodes every message with Foxglove's OMG IDL reader as well): zstd chunks
// with the CRCs of their records, every message on its channel, and each
// /state message byte for byte what the generated DeviceState type
// serialises for the stored sample (deserialised and serialised again).
TEST_F(Review, McapExportIsStructurallyValid) {
  const auto out = dir_.file("s200.mcap");
  auto n = export_mcap(*store_, session("S-200"), out);
  ASSERT_TRUE(n) << n.error().message;
  const std::string b = read_all(out);
  const std::string magic("\x89MCAP0\r\n", 8);
  ASSERT_GT(b.size(), 100u);
  EXPECT_EQ(b.substr(0, 8), magic);
  EXPECT_EQ(b.substr(b.size() - 8), magic);
  // Footer: opcode 0x02, length 20, summary start, summary offset start, CRC.
  const std::size_t footer = b.size() - 8 - 29;
  ASSERT_EQ(static_cast<unsigned char>(b[footer]), 0x02);
  EXPECT_EQ(u64(b, footer + 1), 20u);
  const std::uint64_t summary_start = u64(b, footer + 9);
  const std::uint64_t offsets_start = u64(b, footer + 17);
  EXPECT_LT(summary_start, offsets_start);
  EXPECT_EQ(u32(b, footer + 25), crc32(b.data() + summary_start, footer + 25 - summary_start));
  // Data end record just before the summary, carrying the data-section CRC.
  const std::size_t data_end = summary_start - 13;
  ASSERT_EQ(static_cast<unsigned char>(b[data_end]), 0x0F);
  EXPECT_EQ(u32(b, data_end + 9), crc32(b.data(), data_end));
  const auto content = read_mcap(b, data_end);
  auto schema_of = content.schema_of;
  auto messages = content.messages;
  EXPECT_GE(content.chunks, 1u);
  for (const auto& [topic, enc] : content.encoding_of) EXPECT_EQ(enc, "cdr") << topic;
  EXPECT_EQ(schema_of["/state"], std::make_pair(std::string("rehab::msg::DeviceState"), std::string("omgidl")));
  EXPECT_EQ(schema_of["/events"].first, "rehab::msg::SessionEvent");
  EXPECT_EQ(schema_of["/faults"].first, "rehab::msg::FaultEvent");
  EXPECT_EQ(schema_of["/gaps"].first, "rehab::msg::SequenceGap");
  EXPECT_EQ(schema_of["/tf"].first, "foxglove::FrameTransform");
  EXPECT_EQ(schema_of["/log"].first, "foxglove::Log");
  // 2975 samples, each with its transform; 6 events (start, block start, 2
  // reps, block end, stop), 1 fault, 1 gap, and a log line for each of those.
  EXPECT_EQ(messages["/state"].size(), 2975u);
  EXPECT_EQ(messages["/tf"].size(), 2975u);
  EXPECT_EQ(messages["/events"].size(), 6u);
  EXPECT_EQ(messages["/faults"].size(), 1u);
  EXPECT_EQ(messages["/gaps"].size(), 1u);
  EXPECT_EQ(messages["/log"].size(), 8u);
  std::size_t total = 0;
  for (const auto& [t, v] : messages) total += v.size();
  EXPECT_EQ(total, *n);
  std::vector<recording::StateSample> stored;
  ASSERT_TRUE(store_->for_each_sample(session("S-200").record.key, {}, [&](const recording::StateSample& x) {
    stored.push_back(x);
    return true;
  }));
  ASSERT_EQ(stored.size(), messages["/state"].size());
  msg::DeviceStatePubSubType type;
  for (std::size_t i = 0; i < stored.size(); ++i) {
    const auto& bytes = messages["/state"][i];
    eprosima::fastrtps::rtps::SerializedPayload_t in(static_cast<std::uint32_t>(bytes.size()));
    std::memcpy(in.data, bytes.data(), bytes.size());
    in.length = static_cast<std::uint32_t>(bytes.size());
    msg::DeviceState m;
    ASSERT_TRUE(type.deserialize(&in, &m)) << i;
    EXPECT_EQ(m.sequence_number(), stored[i].sequence);
    EXPECT_EQ(m.timestamp().utc_ns(), stored[i].t_utc_ns);
    EXPECT_EQ(m.joint_position_si(), stored[i].joint_position_si);
    EXPECT_EQ(m.force_N(), stored[i].force_N);
    EXPECT_EQ(m.session_id().to_string(), "S-200");
    msg::DeviceState expect;
    to_device_state(stored[i], recording::DeviceModel::kSpindle, expect);
    eprosima::fastrtps::rtps::SerializedPayload_t again(type.m_typeSize);
    ASSERT_TRUE(type.serialize(&expect, &again));
    ASSERT_EQ(std::string(reinterpret_cast<const char*>(again.data), again.length), bytes) << "sample " << i;
  }
}

// Exports and reports hold patient data: owner-only whatever the umask (a
// login shell's 022 would make them readable by every user), and an export
// over an existing file replaces it whole.
TEST_F(Review, ExportsAndReportsAreOwnerOnlyWhateverTheUmask) {
  const mode_t old = ::umask(022);
  const auto csv = dir_.file("m.csv"), mcap = dir_.file("m.mcap"), html = dir_.file("m.html");
  { std::ofstream(csv) << "an older export\n"; }
  ::chmod(csv.c_str(), 0644);
  const bool exported = export_csv(*store_, session("S-100"), csv) && export_mcap(*store_, session("S-100"), mcap) &&
                        report_session(*store_, session("S-100"), html);
  ::umask(old);
  ASSERT_TRUE(exported);
  for (const auto& f : {csv, mcap, html}) {
    struct stat st {};
    ASSERT_EQ(::stat(f.c_str(), &st), 0) << f;
    EXPECT_EQ(st.st_mode & 07777, 0600u) << f;
    EXPECT_FALSE(std::filesystem::exists(f + ".partial")) << f;
  }
  EXPECT_EQ(read_all(csv).rfind("t_utc_ns,", 0), 0u) << "the older export was replaced whole";
}


TEST_F(Review, SessionReportIsSelfContainedWithThePlots) {
  const auto out = dir_.file("s100.html");
  ASSERT_TRUE(report_session(*store_, session("S-100"), out));
  const std::string html = read_all(out);
  for (const char* id : {"id=\"path-xy\"", "id=\"joint-angles\"", "id=\"interaction-force\"", "id=\"rom\""}) {
    EXPECT_NE(html.find(id), std::string::npos) << id;
  }
  EXPECT_NE(html.find("data-name=\"reference\""), std::string::npos);
  EXPECT_NE(html.find("data-name=\"actual\""), std::string::npos);
  EXPECT_EQ(html.find("<script"), std::string::npos);
  EXPECT_EQ(html.find("src=\"http"), std::string::npos);
  EXPECT_EQ(html.find("href=\"http"), std::string::npos);
  EXPECT_EQ(html.find("@import"), std::string::npos);
  EXPECT_NE(html.find("4.000"), std::string::npos) << "MD x in mm in the metrics table";
}

TEST_F(Review, PatientReportHasTrendsAcrossSessions) {
  const auto out = dir_.file("p001.html");
  ASSERT_TRUE(report_patient(*store_, "P-001", out));
  const std::string html = read_all(out);
  for (const char* id : {"id=\"trend-tracking\"", "id=\"trend-rom\"", "id=\"trend-smoothness\"", "id=\"trend-repetitions\""}) {
    EXPECT_NE(html.find(id), std::string::npos) << id;
  }
  EXPECT_NE(html.find("data-points=\"12\""), std::string::npos) << "4 series x 3 sessions in the tracking trend";
  for (const char* s : {"S-100", "S-101", "S-102"}) EXPECT_NE(html.find(s), std::string::npos);
  auto none = report_patient(*store_, "P-404", dir_.file("none.html"));
  ASSERT_FALSE(none);
  EXPECT_FALSE(std::filesystem::exists(dir_.file("none.html")));
}

namespace {
// The <svg id="ID" ...>...</svg> element of a report ("" when absent).
std::string svg(const std::string& html, const std::string& id) {
  const auto at = html.find("<svg id=\"" + id + "\"");
  if (at == std::string::npos) return "";
  return html.substr(at, html.find("</svg>", at) - at);
}
}  // namespace

TEST_F(Review, SpindleReportShowsTheHandlesOrientationAndTorques) {
  const auto out = dir_.file("s200.html");
  ASSERT_TRUE(report_session(*store_, session("S-200"), out));
  const std::string html = read_all(out);
  // The path plot is the handle's orientation, not a top view of a position.
  const std::string orientation = svg(html, "handle-orientation");
  ASSERT_FALSE(orientation.empty());
  EXPECT_NE(orientation.find("Handle orientation"), std::string::npos);
  EXPECT_NE(orientation.find("rotation about base X (deg)"), std::string::npos);
  EXPECT_NE(orientation.find("rotation about base Y (deg)"), std::string::npos);
  EXPECT_EQ(html.find("Top view"), std::string::npos);
  EXPECT_TRUE(svg(html, "path-xy").empty());
  // The interaction is the handle torques (the fixture's 0.05 N m about z), not the forces.
  const std::string torque = svg(html, "interaction-torque");
  ASSERT_FALSE(torque.empty());
  EXPECT_NE(torque.find("torque (N m)"), std::string::npos);
  for (const char* n : {"|T|", "Tx", "Ty", "Tz"})
    EXPECT_NE(torque.find(std::string("data-name=\"") + n + "\""), std::string::npos) << n;
  EXPECT_TRUE(svg(html, "interaction-force").empty());
  EXPECT_NE(html.find("<th>|T| peak N m</th>"), std::string::npos);
  EXPECT_EQ(html.find("|F| peak N"), std::string::npos);
  // SPINDLE's three joints are angles: one plot, in degrees.
  const std::string joints = svg(html, "joint-angles");
  for (const char* n : {"joint 1 (deg)", "joint 2 (deg)", "joint 3 (deg)"})
    EXPECT_NE(joints.find(n), std::string::npos) << n;
  EXPECT_TRUE(svg(html, "joint-linear").empty());
}

TEST_F(Review, UlrrReportKeepsDegreesAndMillimetresOnSeparateAxes) {
  const auto out = dir_.file("s100.html");
  ASSERT_TRUE(report_session(*store_, session("S-100"), out));
  const std::string html = read_all(out);
  const std::string angles = svg(html, "joint-angles"), linear = svg(html, "joint-linear");
  ASSERT_FALSE(angles.empty());
  ASSERT_FALSE(linear.empty());
  EXPECT_NE(angles.find("data-name=\"joint 1 (deg)\""), std::string::npos);
  EXPECT_NE(angles.find("data-name=\"joint 2 (deg)\""), std::string::npos);
  EXPECT_EQ(angles.find("(mm)"), std::string::npos) << "no millimetres on the angle axis";
  EXPECT_NE(angles.find("angle (deg)"), std::string::npos);
  EXPECT_NE(linear.find("data-name=\"joint 3 (mm)\""), std::string::npos);
  EXPECT_NE(linear.find("position (mm)"), std::string::npos);
  EXPECT_EQ(linear.find("deg"), std::string::npos);
  // The fixture's linear joint is 0.02 m: ticks around 20 mm, not 0.02.
  EXPECT_NE(linear.find(">20.0"), std::string::npos);
  // The ULRR keeps its top view and its handle force.
  EXPECT_FALSE(svg(html, "path-xy").empty());
  EXPECT_FALSE(svg(html, "interaction-force").empty());
}

TEST_F(Review, TrendAxesShowDates) {
  const auto out = dir_.file("p001-dates.html");
  ASSERT_TRUE(report_patient(*store_, "P-001", out));
  const std::string html = read_all(out);
  const std::string tracking = svg(html, "trend-tracking");
  ASSERT_FALSE(tracking.empty());
  // The fixture's sessions: 2025-10-09, -10, -11 (UTC).
  for (const char* d : {">2025-10-09<", ">2025-10-10<", ">2025-10-11<"})
    EXPECT_NE(tracking.find(d), std::string::npos) << d;
  EXPECT_NE(tracking.find("date (UTC)"), std::string::npos);
  EXPECT_EQ(html.find("days since"), std::string::npos);
}

TEST_F(Review, ReportsShowDatesAndTimesInTheZoneTheyAreGiven) {
  // 08:53 UTC is 22:53 the day before in Honolulu (UTC-10, no DST).
  const auto zone = TimeZone::named("Pacific/Honolulu");
  ASSERT_TRUE(zone) << zone.error().message;
  const auto out = dir_.file("p001-honolulu.html");
  ASSERT_TRUE(report_patient(*store_, "P-001", out, *zone));
  const std::string html = read_all(out);
  const std::string tracking = svg(html, "trend-tracking");
  // The first session (22:53 on the 8th locally) lies left of the 9th's
  // tick; on a UTC axis it would lie right of it (08:53 on the 9th).
  const auto tick = tracking.find("class=\"tick date\">2025-10-09<");
  ASSERT_NE(tick, std::string::npos);
  const auto tick_x = tracking.rfind("<text x=\"", tick);
  const auto dot = tracking.find("<circle cx=\"");
  ASSERT_NE(tick_x, std::string::npos);
  ASSERT_NE(dot, std::string::npos);
  EXPECT_LT(std::stod(tracking.substr(dot + 12)), std::stod(tracking.substr(tick_x + 9)));
  EXPECT_NE(tracking.find("date (Pacific/Honolulu)"), std::string::npos);
  EXPECT_NE(html.find("2025-10-08T22:53:20-10:00"), std::string::npos);
  EXPECT_NE(html.find("Times in Pacific/Honolulu"), std::string::npos);
  auto s = session("S-100");
  auto page = session_report_html(*store_, s, *zone);
  ASSERT_TRUE(page);
  EXPECT_NE(page->find("started 2025-10-08T22:53:20-10:00"), std::string::npos);
}

TEST_F(Review, ReportsNameTheVersionAndPrintOnA4) {
  for (const auto& make : {std::function<bool(const std::string&)>([&](const std::string& f) {
                             return static_cast<bool>(report_session(*store_, session("S-100"), f));
                           }),
                           std::function<bool(const std::string&)>([&](const std::string& f) {
                             return static_cast<bool>(report_patient(*store_, "P-001", f));
                           })}) {
    const auto out = dir_.file("versioned.html");
    ASSERT_TRUE(make(out));
    const std::string html = read_all(out);
    // The project's version (CMakeLists.txt project()).
    EXPECT_NE(html.find(std::string("Generated by RehabLink ") + REHAB_TEST_PROJECT_VERSION), std::string::npos);
    EXPECT_NE(html.find("@page{size:A4"), std::string::npos);
    const auto print = html.find("@media print{");
    ASSERT_NE(print, std::string::npos);
    // Plots scale to the A4 width and are not cut across pages.
    EXPECT_NE(html.find("figure.plot svg{width:100%", print), std::string::npos);
    EXPECT_NE(html.find("break-inside:avoid", print), std::string::npos);
  }
}
