// rehab-calibrate command line: simulate -> fit round trip, error paths.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>
#include <sys/wait.h>

namespace {

std::string binary() {
  const char* dir = std::getenv("REHAB_BINARY_DIR");
  return std::string(dir ? dir : ".") + "/bin/rehab-calibrate";
}

struct CliRun {
  int status;
  std::string out;
  std::string err;
};

CliRun run(const std::string& args) {
  const std::string base = testing::TempDir() + "calib_cli";
  const std::string cmd = binary() + " " + args + " >" + base + ".out 2>" + base + ".err";
  const int rc = std::system(cmd.c_str());
  auto slurp = [](const std::string& p) {
    std::ifstream f(p);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
  };
  return {WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, slurp(base + ".out"), slurp(base + ".err")};
}

int lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

TEST(CalibrateCli, SimulateThenFitRecoversOffsets) {
  const std::string csv = testing::TempDir() + "calib_sim.csv";
  CliRun s = run("simulate --model spindle --offsets 2,-3.5,5 --noise-deg 0.3 --outliers 0.05 --seed 3 --samples 1500 --output " + csv);
  ASSERT_EQ(s.status, 0) << s.err;
  CliRun f = run("fit --model spindle --input " + csv + " --json");
  ASSERT_EQ(f.status, 0) << f.err;
  const auto j = nlohmann::json::parse(f.out);
  ASSERT_EQ(j["offsets_deg"].size(), 3u);
  EXPECT_NEAR(j["offsets_deg"][0].get<double>(), 2.0, 0.08);
  EXPECT_NEAR(j["offsets_deg"][1].get<double>(), -3.5, 0.08);
  EXPECT_NEAR(j["offsets_deg"][2].get<double>(), 5.0, 0.08);
  EXPECT_EQ(j["offsets_stddev_deg"].size(), 3u);
  EXPECT_EQ(j["status"], "succeeded");
}

TEST(CalibrateCli, ErrorsAreOneLineAndNonZero) {
  for (const std::string args : {"fit --model spindle --input /nonexistent.csv", "fit --model foo --input x.csv",
                                 "simulate --model spindle --offsets 1,x,2", "simulate --model ulrr --noise-deg 1",
                                 "fit --model spindle"}) {
    CliRun r = run(args);
    EXPECT_NE(r.status, 0) << args;
    EXPECT_EQ(lines(r.err), 1) << args << ": " << r.err;
  }
}

TEST(CalibrateCli, BadCsvNamesTheLine) {
  const std::string csv = testing::TempDir() + "calib_bad.csv";
  std::ofstream(csv) << "t_s,enc1_deg,enc2_deg,enc3_deg,x,y,phi_deg\n0,1,2,3,0,0,0\n0.01,1,two,3,,,\n";
  CliRun r = run("fit --model spindle --input " + csv);
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find(":3:"), std::string::npos) << r.err;
}

TEST(CalibrateCli, MarkerRoundTripRecoversOffsets) {
  const std::string m = testing::TempDir() + "calib_markers.csv";
  CliRun s = run("simulate --model spindle --offsets 2,-3.5,5 --noise-deg 0.3 --outliers 0.05 --seed 4 --samples 1500 "
                 "--markers --dropout 0.05 --output " + m);
  ASSERT_EQ(s.status, 0) << s.err;
  ASSERT_TRUE(std::ifstream(testing::TempDir() + "calib_markers.encoders.csv").good());
  CliRun f = run("fit --model spindle --markers --input " + m + " --json");
  ASSERT_EQ(f.status, 0) << f.err;
  const auto j = nlohmann::json::parse(f.out);
  EXPECT_NEAR(j["offsets_deg"][0].get<double>(), 2.0, 0.05);
  EXPECT_NEAR(j["offsets_deg"][1].get<double>(), -3.5, 0.05);
  EXPECT_NEAR(j["offsets_deg"][2].get<double>(), 5.0, 0.05);
  EXPECT_EQ(j["marker_frames"]["frames"], 1500);
  EXPECT_GT(j["marker_frames"]["skipped"].get<int>(), 0);
  // Text report: the frame count line first.
  CliRun t = run("fit --model spindle --markers --input " + m);
  ASSERT_EQ(t.status, 0) << t.err;
  EXPECT_EQ(t.out.rfind("marker frames: 1500 read, ", 0), 0u) << t.out.substr(0, 200);
}

TEST(CalibrateCli, MarkerInputErrors) {
  const std::string m = testing::TempDir() + "calib_markers_bad.csv";
  std::ofstream(m) << "frame,t_s,marker,x_mm,y_mm,z_mm\n1,0,handle1,1,2,3\n1,0,handle2,1,x,3\n";
  std::ofstream(testing::TempDir() + "calib_markers_bad.encoders.csv") << "t_s,enc1_deg,enc2_deg,enc3_deg\n0,0,0,0\n";
  CliRun r = run("fit --model spindle --markers --input " + m);
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("calib_markers_bad.csv:3: column y_mm"), std::string::npos) << r.err;
  CliRun e = run("fit --model spindle --markers --input " + m + " --encoders /nonexistent.csv");
  EXPECT_EQ(e.status, 1);
  EXPECT_NE(e.err.find("encoder file '/nonexistent.csv'"), std::string::npos) << e.err;
  for (const std::string args : {"simulate --model spindle --markers", "simulate --model spindle --dropout 0.1",
                                 "fit --model spindle --input x.csv --encoders y.csv"}) {
    CliRun u = run(args);
    EXPECT_EQ(u.status, 1) << args;
    EXPECT_EQ(lines(u.err), 1) << args << ": " << u.err;
  }
}

}  // namespace
