// Calibration CSV limits: an oversized file is refused before it is read, a
// line longer than the limit before it is held whole, and a malformed row is
// named by its line with the offending cell shown as text.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <unistd.h>

#include <sstream>
#include <string>

#include "device/calibration/csv.hpp"
#include "device/calibration/markers.hpp"
#include "device/calibration/recording.hpp"
#include "device/core/document_limits.hpp"
#include "tests/support/temp_dir.hpp"

namespace rehab::calib {
namespace {

using ::testing::HasSubstr;

constexpr const char* kPoseHeader = "t_s,enc1_deg,enc2_deg,enc3_deg,x,y,phi_deg\n";

// A file of `bytes` bytes with a valid header; the rest is a hole (no disk used).
std::string sparse_csv(const rehab::testing::TempDir& dir, const std::string& name, std::size_t bytes) {
  const std::string p = dir.file(name);
  { std::ofstream(p, std::ios::binary) << kPoseHeader; }
  EXPECT_EQ(::truncate(p.c_str(), static_cast<off_t>(bytes)), 0);
  return p;
}

TEST(CsvLimits, AnOversizedFileIsRefusedBeforeItIsRead) {
  rehab::testing::TempDir dir("rehab-csv-limits");
  const std::size_t size = doc::kCalibrationCsv.max_bytes + 1;
  const std::string p = sparse_csv(dir, "big.csv", size);
  auto r = read_pose_csv_file(p, DeviceKind::kSpindle);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message, p + ": the file is " + std::to_string(size) + " bytes, larger than the limit of " +
                                   std::to_string(doc::kCalibrationCsv.max_bytes) + " bytes");
  auto m = read_marker_recording(p, p, DeviceKind::kSpindle);
  ASSERT_FALSE(m);
  EXPECT_THAT(m.error().message, HasSubstr("larger than the limit"));
}

TEST(CsvLimits, AStreamIsCutAtTheByteLimit) {
  std::string text = kPoseHeader;
  for (int i = 0; i < 100; ++i) text += std::to_string(i) + ",1,2,3,,,\n";
  std::istringstream in(text);
  csv::Reader r(in, "pipe", doc::CsvLimits{200, 4096});
  ASSERT_TRUE(r.read_header());
  int rows = 0;
  while (r.next()) ++rows;
  ASSERT_TRUE(r.failure());
  EXPECT_THAT(r.failure()->message, HasSubstr("pipe: larger than 200 bytes (at line "));
  EXPECT_LT(rows, 20);
}

TEST(CsvLimits, ALongLineIsRefusedWithItsNumber) {
  std::string text = std::string(kPoseHeader) + "0,1,2,3,,,\n0.1," + std::string(100000, '1') + ",2,3,,,\n";
  std::istringstream in(text);
  auto r = read_pose_csv(in, DeviceKind::kSpindle, "long.csv");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message, "long.csv:3: the line is longer than 4096 bytes");
  std::istringstream header("a," + std::string(5000, 'b') + "\n");
  auto h = read_encoder_csv(header, DeviceKind::kSpindle, "e.csv");
  ASSERT_FALSE(h);
  EXPECT_EQ(h.error().message, "e.csv:1: the line is longer than 4096 bytes");
}

TEST(CsvLimits, MalformedRowsAreNamedAndTheirCellsShownAsText) {
  const std::string junk = "\xFF\xFE" + std::string(3000, 'z');
  std::istringstream in(std::string(kPoseHeader) + "0,1,2,3,,,\n0.1,1," + junk + ",3,,,\n");
  auto r = read_pose_csv(in, DeviceKind::kSpindle, "bad.csv");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message, "bad.csv:3: column enc2_deg: '??" + std::string(38, 'z') + "...' is not a finite number");
  EXPECT_TRUE(doc::check_utf8(r.error().message));

  std::istringstream markers("frame,t_s,marker,x_mm,y_mm,z_mm\n1,0,h\xC3\xA9\xFF,1,2\n");
  auto m = read_marker_csv(markers, DeviceKind::kSpindle, "m.csv");
  ASSERT_FALSE(m);
  EXPECT_EQ(m.error().message, "m.csv:2: 5 cells where the header has 6");
  std::istringstream twice("frame,t_s,marker,x_mm,y_mm,z_mm\n1,0,\xFF\xFF,1,2,3\n1,0,\xFF\xFF,1,2,3\n");
  m = read_marker_csv(twice, DeviceKind::kSpindle, "m.csv");
  ASSERT_FALSE(m);
  EXPECT_EQ(m.error().message, "m.csv:3: marker ?? appears twice in frame 1");
}

}  // namespace
}  // namespace rehab::calib
