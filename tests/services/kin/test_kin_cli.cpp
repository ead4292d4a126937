// rehab-kin, run as a program: output formats, the conventions' sanity
// value, batch mode, and every error path with its exit code.
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "device/kinematics/trajectory.hpp"

extern char** environ;

namespace {

using nlohmann::json;

struct Outcome {
  int code = -1;
  std::string out;
  std::string err;
  json j() const { return json::parse(out); }
  std::vector<std::string> lines() const {
    std::vector<std::string> v;
    std::istringstream s(out);
    for (std::string l; std::getline(s, l);) v.push_back(l);
    return v;
  }
};

std::string slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// Runs rehab-kin with args, stdin from `input`; no shell involved.
Outcome kin(const std::vector<std::string>& args, const std::string& input = "") {
  char dir_tmpl[] = "/tmp/rehab-kin-test-XXXXXX";
  const char* dir = mkdtemp(dir_tmpl);
  if (dir == nullptr) return {};
  const std::string in = std::string(dir) + "/in", out = std::string(dir) + "/out", err = std::string(dir) + "/err";
  std::ofstream(in) << input;
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, in.c_str(), O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  posix_spawn_file_actions_addopen(&fa, 2, err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  std::vector<std::string> argv_s = {REHAB_KIN_EXE};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  Outcome r;
  if (posix_spawn(&pid, REHAB_KIN_EXE, &fa, nullptr, argv.data(), environ) == 0) {
    int status = 0;
    waitpid(pid, &status, 0);
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }
  posix_spawn_file_actions_destroy(&fa);
  r.out = slurp(out);
  r.err = slurp(err);
  std::remove(in.c_str());
  std::remove(out.c_str());
  std::remove(err.c_str());
  rmdir(dir);
  return r;
}

// A failure: the exit code, nothing on stdout, exactly one line on stderr.
void expect_failure(const Outcome& r, int code, const std::string& needle = "") {
  EXPECT_EQ(r.code, code) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  ASSERT_FALSE(r.err.empty());
  EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << r.err;  // one line
  EXPECT_EQ(r.err.rfind("rehab-kin", 0), 0u) << r.err;
  if (!needle.empty()) {
    EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
  }
}

std::vector<double> csv(const std::string& line) {
  std::vector<double> v;
  std::stringstream s(line);
  for (std::string f; std::getline(s, f, ',');) v.push_back(std::stod(f));
  return v;
}

// ---- smoke (also run under the sanitizers: a few spawns only) ---------------

TEST(KinCliSmoke, MainPaths) {
  Outcome r = kin({"spindle", "ik", "--pose", "0,0,30"});
  ASSERT_EQ(r.code, 0) << r.err;
  const json j = r.j();
  for (const auto& t : j.at("theta_deg")) EXPECT_NEAR(t.get<double>(), -19.8702, 5e-5);
  r = kin({"ulrr", "ik", "--batch"}, "0,220\n0,900\n0,380,50\n");
  EXPECT_EQ(r.code, 1);
  ASSERT_EQ(r.lines().size(), 3u);
  EXPECT_EQ(r.lines()[1].rfind("error,line 2: ", 0), 0u);
  r = kin({"trajectory", "ulrr", "eight", "--rate-hz", "10"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.lines().at(0), "t_s,x_mm,y_mm,vx_mm_s,vy_mm_s");
  expect_failure(kin({"trajectory", "ulrr", "circle", "--rate-hz", "0"}), 64, "rate");
}

// ---- general --------------------------------------------------------------

TEST(KinCli, HelpDocumentsExitCodes) {
  const Outcome r = kin({"--help"});
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("Exit codes"), std::string::npos);
  EXPECT_NE(r.out.find("64  usage"), std::string::npos);
  EXPECT_EQ(kin({"spindle", "ik", "--help"}).code, 0);
  EXPECT_EQ(kin({"trajectory", "ulrr", "--help"}).code, 0);
}

// --json: the CSV outputs as one JSON array, JSON unchanged, the exit codes kept.
TEST(KinCli, JsonEverywhere) {
  Outcome r = kin({"trajectory", "ulrr", "eight", "--rate-hz", "10", "--json"});
  ASSERT_EQ(r.code, 0) << r.err;
  json j = r.j();
  ASSERT_TRUE(j.is_array());
  ASSERT_GT(j.size(), 2u);
  EXPECT_EQ(j[0].at("t_s").get<double>(), 0.0);
  EXPECT_EQ(j[0].at("y_mm").get<double>(), 220.0);
  EXPECT_NEAR(j[1].at("t_s").get<double>(), 0.1, 1e-12);
  r = kin({"--json", "ulrr", "ik", "--batch"}, "0,220\n0,900\n");
  EXPECT_EQ(r.code, 1);
  j = r.j();
  ASSERT_EQ(j.size(), 2u);
  EXPECT_EQ(j[0].size(), 2u);
  EXPECT_TRUE(j[0][0].is_number());
  EXPECT_EQ(j[1].at("error").get<std::string>().rfind("line 2: ", 0), 0u) << j[1];
  r = kin({"spindle", "ik", "--pose", "0,0,30", "--json"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NEAR(r.j().at("theta_deg")[0].get<double>(), -19.8702, 5e-5);
  r = kin({"spindle", "ik", "--batch", "--json"}, "");
  EXPECT_EQ(r.code, 0);
  EXPECT_EQ(r.j(), json::array());
}

TEST(KinCli, MissingOrUnknownCommands) {
  expect_failure(kin({}), 64, "choose a command: spindle | ulrr | trajectory");
  expect_failure(kin({"spindle"}), 64, "rehab-kin spindle: choose a command: ik | fk | workspace | sweep");
  expect_failure(kin({"ulrr"}), 64, "ik | fk");
  expect_failure(kin({"robot"}), 64);
  expect_failure(kin({"spindle", "ik", "--pose", "0,0,0", "--bogus"}), 64, "--bogus");
}

// ---- SPINDLE ---------------------------------------------------------------

TEST(KinCliSpindle, SanityValueOfTheConventions) {
  const Outcome r = kin({"spindle", "ik", "--pose", "0,0,30"});
  ASSERT_EQ(r.code, 0) << r.err;
  const json j = r.j();
  ASSERT_EQ(j["theta_deg"].size(), 3u);
  for (const auto& t : j["theta_deg"]) EXPECT_NEAR(t.get<double>(), -19.8702, 5e-5);
  EXPECT_EQ(j["phi_deg"], 30.0);
  EXPECT_TRUE(j.contains("working_mode"));
  EXPECT_EQ(j["geometry"]["gamma2_deg"].get<double>(), 72.0);
}

TEST(KinCliSpindle, IkSeedModeAndGeometry) {
  const Outcome seeded = kin({"spindle", "ik", "--pose", "-0.1,0.2,10", "--seed", "-5,5,0"});
  ASSERT_EQ(seeded.code, 0) << seeded.err;
  const Outcome mode = kin({"spindle", "ik", "--pose=-0.1,0.2,10", "--mode", "0"});
  ASSERT_EQ(mode.code, 0) << mode.err;
  EXPECT_EQ(mode.j()["working_mode"], 0);
  const Outcome geo = kin({"spindle", "ik", "--pose", "0,0,30", "--gamma2", "74", "--gamma1", "90"});
  ASSERT_EQ(geo.code, 0) << geo.err;
  EXPECT_EQ(geo.j()["geometry"]["gamma2_deg"].get<double>(), 74.0);
  EXPECT_NE(geo.j()["theta_deg"][0].get<double>(), seeded.j()["theta_deg"][0].get<double>());
}

TEST(KinCliSpindle, IkErrors) {
  expect_failure(kin({"spindle", "ik", "--pose", "2,0,0"}), 64, "x^2 + y^2 > 1");
  expect_failure(kin({"spindle", "ik", "--pose", "0,a,30"}), 64, "field 2 'a' is not a number");
  expect_failure(kin({"spindle", "ik", "--pose", "0,0"}), 64, "expected 3 comma-separated numbers");
  expect_failure(kin({"spindle", "ik", "--pose", "0,0,0,0"}), 64, "got 4 fields");
  expect_failure(kin({"spindle", "ik", "--pose", "0,,0"}), 64, "is not a number");
  expect_failure(kin({"spindle", "ik", "--pose", "0,0,nan"}), 64, "not finite");
  expect_failure(kin({"spindle", "ik", "--pose", "0,0,1e999"}), 64);
  expect_failure(kin({"spindle", "ik", "--pose", "0,0,30x"}), 64, "is not a number");
  expect_failure(kin({"spindle", "ik"}), 64, "give --pose");
  expect_failure(kin({"spindle", "ik", "--pose", "0,0,0", "--batch"}), 64, "excludes");
  expect_failure(kin({"spindle", "ik", "--pose", "0,0,0", "--seed", "1,2"}), 64, "--seed");
  expect_failure(kin({"spindle", "ik", "--pose", "0,0,0", "--mode", "8"}), 64, "--mode");
  expect_failure(kin({"spindle", "ik", "--pose", "0,0,0", "--gamma1", "130"}), 64, "gamma1");
  expect_failure(kin({"spindle", "ik", "--pose", "0,0,0", "--alpha2", "0"}), 64, "alpha2");
  expect_failure(kin({"spindle", "ik", "--pose", "0,0,0", "--gamma2", "abc"}), 64, "--gamma2");
  // In the hemisphere but out of reach of a leg: unreachable.
  expect_failure(kin({"spindle", "ik", "--pose", "0.9,0,80", "--alpha1", "60", "--alpha2", "60"}), 1,
                 "cannot reach");
  expect_failure(kin({"spindle", "ik", "--pose", "0.9,0,80", "--mode", "3", "--alpha1", "60", "--alpha2", "60"}),
                 1);
}

TEST(KinCliSpindle, FkRoundTripWithResidualAndIterations) {
  const Outcome ik = kin({"spindle", "ik", "--pose", "0.2,-0.1,25"});
  ASSERT_EQ(ik.code, 0);
  std::string theta;
  const json ikj = ik.j();
  for (const auto& t : ikj["theta_deg"]) theta += (theta.empty() ? "" : ",") + std::to_string(t.get<double>());
  const Outcome fk = kin({"spindle", "fk", "--theta", theta});
  ASSERT_EQ(fk.code, 0) << fk.err;
  const json j = fk.j();
  EXPECT_NEAR(j["x"].get<double>(), 0.2, 1e-6);
  EXPECT_NEAR(j["y"].get<double>(), -0.1, 1e-6);
  EXPECT_NEAR(j["phi_deg"].get<double>(), 25.0, 1e-4);
  EXPECT_LT(j["residual"].get<double>(), 1e-12);
  EXPECT_GE(j["iterations"].get<int>(), 0);
  const Outcome seeded = kin({"spindle", "fk", "--theta", theta, "--seed", "0.2,-0.1,25"});
  ASSERT_EQ(seeded.code, 0) << seeded.err;
  EXPECT_NEAR(seeded.j()["x"].get<double>(), 0.2, 1e-6);
}

TEST(KinCliSpindle, FkErrors) {
  expect_failure(kin({"spindle", "fk", "--theta", "1,2"}), 64, "--theta");
  expect_failure(kin({"spindle", "fk", "--theta", "1,b,3"}), 64, "not a number");
  expect_failure(kin({"spindle", "fk"}), 64, "give --theta");
  expect_failure(kin({"spindle", "fk", "--theta", "0,0,0", "--seed", "2,0,0"}), 64, "--seed");
  expect_failure(kin({"spindle", "fk", "--theta", "0,0,0", "--seed", "0,0"}), 64, "--seed");
  expect_failure(kin({"spindle", "fk", "--theta", "0,90,-90", "--alpha1", "20", "--alpha2", "20"}), 1,
                 "no assembly mode");
}

TEST(KinCliSpindle, IkBatchSeedsEachLineWithThePrevious) {
  // A small tilt sweep: the solutions must vary continuously (branch kept).
  std::string input;
  for (int i = 0; i <= 20; ++i) {
    input += std::to_string(0.02 * i) + ",0," + std::to_string(2.0 * i) + "\n";
  }
  const Outcome r = kin({"spindle", "ik", "--batch"}, input);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(r.err.empty());
  const auto lines = r.lines();
  ASSERT_EQ(lines.size(), 21u);
  std::vector<double> prev = csv(lines[0]);
  ASSERT_EQ(prev.size(), 3u);
  for (const std::string& l : lines) {
    const std::vector<double> v = csv(l);
    ASSERT_EQ(v.size(), 3u) << l;
    for (int k = 0; k < 3; ++k) EXPECT_LT(std::abs(v[k] - prev[k]), 10.0) << l;
    prev = v;
  }
  // Line i seeded with line i-1 equals the single call with that --seed.
  const std::vector<double> l9 = csv(lines[9]);
  const Outcome one = kin({"spindle", "ik", "--pose", "0.2,0,20", "--seed",
                       std::to_string(l9[0]) + "," + std::to_string(l9[1]) + "," + std::to_string(l9[2])});
  ASSERT_EQ(one.code, 0);
  const std::vector<double> l10 = csv(lines[10]);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(one.j()["theta_deg"][k].get<double>(), l10[k], 1e-6);
}

TEST(KinCliSpindle, BatchErrorLinesAndExitCode) {
  // Malformed lines: exit 64; the batch goes on, one output line per input line.
  Outcome r = kin({"spindle", "ik", "--batch"}, "0,0,30\n2,0,0\nabc\n\n0,0\n0.1,0,5\r\n");
  EXPECT_EQ(r.code, 64);
  auto lines = r.lines();
  ASSERT_EQ(lines.size(), 6u);
  EXPECT_NEAR(csv(lines[0])[0], -19.8702, 5e-5);
  EXPECT_EQ(lines[1].rfind("error,line 2: ", 0), 0u) << lines[1];
  EXPECT_EQ(lines[2].rfind("error,line 3: ", 0), 0u);
  EXPECT_EQ(lines[3], "error,line 4: empty line");
  EXPECT_EQ(lines[4].rfind("error,line 5: ", 0), 0u);
  EXPECT_EQ(csv(lines[5]).size(), 3u);
  for (const std::string& l : lines) {
    if (l.rfind("error,", 0) == 0) {
      EXPECT_EQ(l.find(',', 6), std::string::npos) << l;  // the reason has no comma
    }
  }
  EXPECT_NE(r.err.find("4 of 6 lines failed"), std::string::npos) << r.err;
  // Only unreachable lines: exit 1.
  r = kin({"spindle", "ik", "--batch", "--alpha1", "60", "--alpha2", "60"}, "0,0,10\n0.9,0,80\n0,0,20\n");
  EXPECT_EQ(r.code, 1);
  lines = r.lines();
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(lines[1].rfind("error,line 2: inverse kinematics: leg", 0), 0u) << lines[1];
  EXPECT_EQ(csv(lines[2]).size(), 3u);
  // Empty input: nothing to do, success.
  r = kin({"spindle", "ik", "--batch"}, "");
  EXPECT_EQ(r.code, 0);
  EXPECT_TRUE(r.out.empty());
}

TEST(KinCliSpindle, FkBatchColdThenWarm) {
  std::string poses;
  for (int i = 0; i <= 30; ++i) {
    const double a = 0.05 * i;
    poses += std::to_string(0.3 * std::sin(a)) + "," + std::to_string(0.2 * std::cos(a) - 0.2) + "," +
             std::to_string(40.0 * std::sin(2 * a)) + "\n";
  }
  const Outcome ik = kin({"spindle", "ik", "--batch"}, poses);
  ASSERT_EQ(ik.code, 0) << ik.err;
  const Outcome fk = kin({"spindle", "fk", "--batch"}, ik.out + "1,2\n");
  EXPECT_EQ(fk.code, 64);  // the malformed last line
  const auto got = fk.lines();
  ASSERT_EQ(got.size(), 32u);
  std::istringstream ps(poses);
  for (std::size_t i = 0; i < 31; ++i) {
    std::string pl;
    std::getline(ps, pl);
    const std::vector<double> want = csv(pl), have = csv(got[i]);
    ASSERT_EQ(have.size(), 3u) << got[i];
    EXPECT_NEAR(have[0], want[0], 1e-8) << i;
    EXPECT_NEAR(have[1], want[1], 1e-8) << i;
    EXPECT_NEAR(have[2], want[2], 1e-6) << i;
  }
  EXPECT_EQ(got[31].rfind("error,line 32: ", 0), 0u);
  // An unreachable line in the middle: error line, the batch continues cold.
  const Outcome mixed = kin({"spindle", "fk", "--batch"}, "0,0,0\n90,90,90\n1,1,1\n");
  EXPECT_EQ(mixed.code, 1);
  const auto ml = mixed.lines();
  ASSERT_EQ(ml.size(), 3u);
  EXPECT_EQ(csv(ml[0]).size(), 3u);
  EXPECT_EQ(ml[1].rfind("error,line 2: forward kinematics", 0), 0u) << ml[1];
  EXPECT_EQ(csv(ml[2]).size(), 3u);
}

TEST(KinCliSpindle, WorkspaceJson) {
  Outcome r = kin({"spindle", "workspace"});
  ASSERT_EQ(r.code, 0) << r.err;
  json j = r.j();
  EXPECT_EQ(j["points"], 6840);
  EXPECT_GT(j["gci"].get<double>(), 0.0);
  EXPECT_LT(j["gci"].get<double>(), 1.0);
  EXPECT_TRUE(j.contains("gmel"));
  r = kin({"spindle", "workspace", "--gamma1", "90", "--gamma2", "74", "--step", "30", "--tilt-max", "60"});
  ASSERT_EQ(r.code, 0) << r.err;
  j = r.j();
  EXPECT_EQ(j["points"], 3 * 12 * 7);
  EXPECT_EQ(j["geometry"]["gamma2_deg"].get<double>(), 74.0);
  r = kin({"spindle", "workspace", "--step", "30", "--weighting", "solid-angle", "--set", "regular", "--reading",
           "infinity-norm"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.j()["options"]["set"], "regular");
  expect_failure(kin({"spindle", "workspace", "--step", "0"}), 64, "workspace");
  expect_failure(kin({"spindle", "workspace", "--gamma2", "150"}), 64, "gamma2");
  expect_failure(kin({"spindle", "workspace", "--set", "all"}), 64, "--set");
  expect_failure(kin({"spindle", "workspace", "--step", "x"}), 64, "--step");
}

TEST(KinCliSpindle, SweepCsv) {
  const Outcome r = kin({"spindle", "sweep", "--gamma1-min", "85", "--gamma1-max", "90", "--gamma1-step", "5",
                     "--gamma2-min", "70", "--gamma2-max", "74", "--gamma2-step", "2", "--step", "30"});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto lines = r.lines();
  ASSERT_EQ(lines.size(), 1u + 2 * 3);
  EXPECT_EQ(lines[0], "gamma1_deg,gamma2_deg,gci,gmel,points,reachable,singular");
  EXPECT_EQ(csv(lines[1])[0], 85.0);
  EXPECT_EQ(csv(lines[1])[1], 70.0);
  EXPECT_EQ(csv(lines[6])[1], 74.0);
  EXPECT_EQ(csv(lines[1]).size(), 7u);
  expect_failure(kin({"spindle", "sweep", "--gamma1-step", "0"}), 64, "sweep");
  expect_failure(kin({"spindle", "sweep", "--gamma2-min", "80", "--gamma2-max", "70"}), 64, "sweep");
}

// ---- ULRR ------------------------------------------------------------------

TEST(KinCliUlrr, InverseSolutionOfPositions) {
  Outcome r = kin({"ulrr", "ik", "--pos", "0,380"});
  ASSERT_EQ(r.code, 0) << r.err;
  json j = r.j();
  // Symmetric about +Y: theta1 = 90 + delta, theta2 = 90 - delta.
  const double delta = std::acos((380.0 * 380 + 315.0 * 315 - 385.0 * 385) / (2 * 380.0 * 315)) * 180 / M_PI;
  EXPECT_NEAR(j["theta_deg"][0].get<double>(), 90 + delta, 1e-9);
  EXPECT_NEAR(j["theta_deg"][1].get<double>(), 90 - delta, 1e-9);
  EXPECT_FALSE(j.contains("z_mm"));
  EXPECT_GE(j["condition"].get<double>(), 1.0);
  r = kin({"ulrr", "ik", "--pos", "100,420,150"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.j()["z_mm"].get<double>(), 150.0);
  r = kin({"ulrr", "ik", "--pos", "0,380", "--l1", "300", "--l2", "330", "--l3", "400", "--l4", "370"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.j()["theta_deg"][0].get<double>(), 90 + delta);
}

TEST(KinCliUlrr, IkErrors) {
  expect_failure(kin({"ulrr", "ik", "--pos", "0,900"}), 1, "out of reach");
  expect_failure(kin({"ulrr", "ik", "--pos", "0,30"}), 1, "too close");
  expect_failure(kin({"ulrr", "ik", "--pos", "0,0"}), 1, "drive axis");
  expect_failure(kin({"ulrr", "ik", "--pos", "300,-200"}), 1, "mirrored assembly");
  expect_failure(kin({"ulrr", "ik", "--pos", "0,300,400"}), 1, "lift z = 400.000 mm");
  expect_failure(kin({"ulrr", "ik", "--pos", "0,300,-5"}), 1, "lift");
  expect_failure(kin({"ulrr", "ik", "--pos", "0"}), 64, "expected 2 or 3");
  expect_failure(kin({"ulrr", "ik", "--pos", "0,1,2,3"}), 64, "got 4 fields");
  expect_failure(kin({"ulrr", "ik", "--pos", "x,300"}), 64, "not a number");
  expect_failure(kin({"ulrr", "ik"}), 64, "give --pos");
  expect_failure(kin({"ulrr", "ik", "--pos", "0,300", "--l1", "-3"}), 64, "l1");
  expect_failure(kin({"ulrr", "ik", "--pos", "0,300", "--lift-min", "10", "--lift-max", "5"}), 64, "lift");
}

TEST(KinCliUlrr, ForwardAndAssemblyModes) {
  const Outcome ik = kin({"ulrr", "ik", "--pos", "-50,300,20"});
  ASSERT_EQ(ik.code, 0);
  const json a = ik.j();
  const std::string theta = std::to_string(a["theta_deg"][0].get<double>()) + "," +
                            std::to_string(a["theta_deg"][1].get<double>());
  Outcome r = kin({"ulrr", "fk", "--theta", theta + ",20"});
  ASSERT_EQ(r.code, 0) << r.err;
  json j = r.j();
  EXPECT_NEAR(j["x_mm"].get<double>(), -50.0, 1e-4);
  EXPECT_NEAR(j["y_mm"].get<double>(), 300.0, 1e-4);
  EXPECT_EQ(j["z_mm"].get<double>(), 20.0);
  EXPECT_EQ(j["assembly"], "physical");
  r = kin({"ulrr", "fk", "--theta", theta, "--assembly", "mirrored"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_GT(std::abs(r.j()["y_mm"].get<double>() - 300.0), 10.0);
  expect_failure(kin({"ulrr", "fk", "--theta", "10,10"}), 1, "elbows coincide");
  expect_failure(kin({"ulrr", "fk", "--theta", "180,0", "--l1", "500", "--l2", "500"}), 1, "too far apart");
  expect_failure(kin({"ulrr", "fk", "--theta", "91,90", "--l3", "300"}), 1, "too close");
  expect_failure(kin({"ulrr", "fk", "--theta", "150,30,999"}), 1, "lift");
  expect_failure(kin({"ulrr", "fk", "--theta", "150"}), 64, "--theta");
  expect_failure(kin({"ulrr", "fk", "--theta", "150,30", "--assembly", "up"}), 64, "--assembly");
  expect_failure(kin({"ulrr", "fk"}), 64, "give --theta");
}

TEST(KinCliUlrr, BatchFormats) {
  Outcome r = kin({"ulrr", "ik", "--batch"}, "0,220\n0,380,50\n0,900\n1,2,3,4\n100,420\n");
  EXPECT_EQ(r.code, 64);
  auto l = r.lines();
  ASSERT_EQ(l.size(), 5u);
  EXPECT_EQ(csv(l[0]).size(), 2u);
  ASSERT_EQ(csv(l[1]).size(), 3u);
  EXPECT_EQ(csv(l[1])[2], 50.0);
  EXPECT_EQ(l[2].rfind("error,line 3: point out of reach", 0), 0u) << l[2];
  EXPECT_EQ(l[3].rfind("error,line 4: ", 0), 0u);
  EXPECT_EQ(csv(l[4]).size(), 2u);
  // Back through the forward kinematics.
  const Outcome fk = kin({"ulrr", "fk", "--batch"}, l[0] + "\n" + l[1] + "\n" + l[4] + "\n10,10\n");
  EXPECT_EQ(fk.code, 1);  // the coincident-elbow line
  const auto f = fk.lines();
  ASSERT_EQ(f.size(), 4u);
  EXPECT_NEAR(csv(f[0])[0], 0.0, 1e-6);
  EXPECT_NEAR(csv(f[0])[1], 220.0, 1e-6);
  ASSERT_EQ(csv(f[1]).size(), 3u);
  EXPECT_NEAR(csv(f[1])[1], 380.0, 1e-6);
  EXPECT_EQ(csv(f[1])[2], 50.0);
  EXPECT_NEAR(csv(f[2])[0], 100.0, 1e-6);
  EXPECT_EQ(f[3].rfind("error,line 4: elbows coincide", 0), 0u);
  EXPECT_EQ(kin({"ulrr", "ik", "--batch"}, "0,220\n").code, 0);
  expect_failure(kin({"ulrr", "ik", "--batch", "--pos", "0,220"}), 64, "excludes");
}

// ---- trajectories --------------------------------------------------------------

TEST(KinCliTrajectory, CsvFormatAndSampling) {
  for (const char* name : {"circle", "square", "arc", "eight", "coop-circle"}) {
    const Outcome r = kin({"trajectory", "ulrr", name, "--rate-hz", "50"});
    ASSERT_EQ(r.code, 0) << name << r.err;
    const auto l = r.lines();
    ASSERT_GT(l.size(), 2u);
    EXPECT_EQ(l[0], "t_s,x_mm,y_mm,vx_mm_s,vy_mm_s");
    EXPECT_EQ(l[1], "0,0,220,0,0") << name;
    const auto ex = rehab::kin::parse_ulrr_exercise(name);
    ASSERT_TRUE(ex);
    const auto traj = rehab::kin::make_ulrr_trajectory(*ex);
    ASSERT_TRUE(traj);
    EXPECT_EQ(l.size() - 1, static_cast<std::size_t>(std::ceil(traj->duration_s() * 50 - 1e-9)) + 1) << name;
    const std::vector<double> last = csv(l.back());
    EXPECT_NEAR(last[1], 0.0, 1e-9);
    EXPECT_NEAR(last[2], 220.0, 1e-9);
    double vmax = 0.0;
    for (std::size_t i = 1; i < l.size(); ++i) {
      const std::vector<double> v = csv(l[i]);
      ASSERT_EQ(v.size(), 5u);
      EXPECT_NEAR(v[0], static_cast<double>(i - 1) / 50.0, 1e-12);
      vmax = std::max(vmax, std::hypot(v[3], v[4]));
    }
    EXPECT_NEAR(vmax, 100.0, 1e-6) << name;
  }
}

TEST(KinCliTrajectory, SpeedLapsAndJoints) {
  Outcome r = kin({"trajectory", "ulrr", "square", "--speed-mm-s", "50", "--rate-hz", "20"});
  ASSERT_EQ(r.code, 0) << r.err;
  double vmax = 0.0;
  const auto l = r.lines();
  for (std::size_t i = 1; i < l.size(); ++i) vmax = std::max(vmax, std::hypot(csv(l[i])[3], csv(l[i])[4]));
  EXPECT_NEAR(vmax, 50.0, 1e-6);
  const Outcome two = kin({"trajectory", "ulrr", "square", "--speed-mm-s", "50", "--rate-hz", "20", "--laps", "2"});
  ASSERT_EQ(two.code, 0);
  EXPECT_GT(two.lines().size(), l.size() + l.size() / 2);
  r = kin({"trajectory", "ulrr", "arc", "--joints", "--rate-hz", "10"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.lines()[0], "t_s,x_mm,y_mm,vx_mm_s,vy_mm_s,t1_deg,t2_deg");
  EXPECT_EQ(csv(r.lines()[1]).size(), 7u);
  EXPECT_NEAR(csv(r.lines()[1])[5], 180.248034452, 1e-6);
  r = kin({"trajectory", "ulrr", "eight", "--accel-mm-s2", "200", "--jerk-mm-s3", "1000"});
  ASSERT_EQ(r.code, 0) << r.err;
}

TEST(KinCliTrajectory, Errors) {
  expect_failure(kin({"trajectory", "ulrr", "circle", "--rate-hz", "0"}), 64, "rate");
  expect_failure(kin({"trajectory", "ulrr", "circle", "--rate-hz", "-10"}), 64, "rate");
  expect_failure(kin({"trajectory", "ulrr", "circle", "--rate-hz", "1e6"}), 64, "rate");
  expect_failure(kin({"trajectory", "ulrr", "circle", "--rate-hz", "fast"}), 64, "--rate-hz");
  expect_failure(kin({"trajectory", "ulrr", "circle", "--speed-mm-s", "0"}), 64, "speed");
  expect_failure(kin({"trajectory", "ulrr", "circle", "--speed-mm-s", "5000"}), 64, "speed");
  expect_failure(kin({"trajectory", "ulrr", "circle", "--accel-mm-s2", "-1"}), 64, "acceleration");
  expect_failure(kin({"trajectory", "ulrr", "circle", "--jerk-mm-s3", "0"}), 64, "jerk");
  expect_failure(kin({"trajectory", "ulrr", "circle", "--laps", "0"}), 64, "laps");
  expect_failure(kin({"trajectory", "ulrr", "circle", "--laps", "1000", "--rate-hz", "100000"}), 64, "samples");
  expect_failure(kin({"trajectory", "ulrr", "triangle"}), 64, "triangle");
  expect_failure(kin({"trajectory", "ulrr"}), 64, "exercise");
  expect_failure(kin({"trajectory", "spindle", "circle"}), 64);
  expect_failure(kin({"trajectory"}), 64, "choose a command: ulrr");
}

}  // namespace
