// Plan documents: syntax, every validation rule, conversion to SI and back.
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "clinic/prescription/plan.hpp"
#include "clinic/prescription/timefmt.hpp"
#include "device/core/document_limits.hpp"
#include "device/core/units.hpp"

namespace rehab::prescription {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;

constexpr std::int64_t kNow = 1'741'000'000'000'000'000;  // 2025-03-03

std::string source_dir() {
  if (const char* s = std::getenv("REHAB_SOURCE_DIR")) return s;
  return REHAB_TEST_SOURCE_DIR;
}
std::string read(const std::string& rel) {
  std::ifstream f(source_dir() + "/" + rel);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

json ulrr_doc() {
  return json::parse(R"({
    "limits": {"rom_x_mm": [-150, 150], "rom_y_mm": [100, 450], "rom_z_mm": [0, 200],
               "max_speed_mm_s": 150, "max_force_n": 40},
    "schedule": {"sessions_per_day": 1, "sessions_per_week": 5},
    "blocks": [{"mode": "passive_trajectory", "trajectory": "square", "speed_mm_s": 100, "repetitions": 3}]
  })");
}
json spindle_doc() {
  return json::parse(R"({
    "limits": {"rom_x_deg": [-45, 45], "rom_y_deg": [-45, 45], "rom_z_deg": [-90, 90],
               "max_speed_deg_s": 90, "max_force_n": 30, "max_torque_nm": 3},
    "schedule": {"sessions_per_day": 1, "sessions_per_week": 5},
    "blocks": [{"mode": "passive_trajectory", "adl_task": "jar", "repetitions": 3}]
  })");
}

const DeviceCaps kUlrr = default_caps(DeviceModel::kUlrr);
const DeviceCaps kSpindle = default_caps(DeviceModel::kSpindle);

// The errors of a document, as "path" strings.
std::vector<std::string> paths(const PlanCheck& c) {
  std::vector<std::string> p;
  for (const auto& e : c.errors) p.push_back(e.path);
  return p;
}
const FieldError* find(const PlanCheck& c, const std::string& path) {
  for (const auto& e : c.errors)
    if (e.path == path) return &e;
  return nullptr;
}

PlanCheck check_block(const json& base, const json& block, const DeviceCaps& caps) {
  json d = base;
  d["blocks"] = json::array({block});
  return check_plan(d, caps, kNow);
}

// ---------------------------------------------------------------- examples

TEST(PlanExamples, UlrrTomlExampleIsValidAndInSi) {
  auto doc = read_plan_document(read("deploy/clinic/plans/ulrr-passive-and-cooperative.toml"), PlanFormat::kToml);
  ASSERT_TRUE(doc) << describe(doc.error());
  auto c = check_plan(*doc, kUlrr, kNow);
  ASSERT_TRUE(c.ok()) << describe(c.errors);
  const Plan& p = *c.plan;
  EXPECT_EQ(p.model, DeviceModel::kUlrr);
  ASSERT_EQ(p.blocks.size(), 6u);
  EXPECT_EQ(p.blocks[0].mode, Mode::kPassiveTrajectory);
  EXPECT_EQ(p.blocks[0].trajectory, Trajectory::kSquare);
  EXPECT_DOUBLE_EQ(p.blocks[0].path_size_m, 0.2);
  EXPECT_DOUBLE_EQ(p.blocks[0].path_speed_m_s, 0.1);
  EXPECT_EQ(p.blocks[0].repetitions, 5u);
  EXPECT_DOUBLE_EQ(p.blocks[0].rest_s, 30.0);
  // Defaults are made explicit: the paper's circle, 100 mm/s.
  EXPECT_DOUBLE_EQ(p.blocks[1].path_size_m, 0.2);
  EXPECT_DOUBLE_EQ(p.blocks[1].path_speed_m_s, 0.1);
  // K = 0.02 N/mm is 20 N/m.
  EXPECT_EQ(p.blocks[2].mode, Mode::kCooperativeSpring);
  EXPECT_DOUBLE_EQ(p.blocks[2].spring_stiffness_N_m, 20.0);
  EXPECT_EQ(p.blocks[2].trajectory, Trajectory::kCooperativeCircle);
  EXPECT_DOUBLE_EQ(p.blocks[3].admittance_damping_Ns_m, 20.0);
  EXPECT_DOUBLE_EQ(p.blocks[3].admittance_mass_kg, 2.0);
  EXPECT_DOUBLE_EQ(p.blocks[4].assist_gain, 0.5);
  EXPECT_DOUBLE_EQ(p.blocks[4].assist_deadband_si, 0.01);
  EXPECT_DOUBLE_EQ(p.blocks[5].duration_s, 60.0);
  EXPECT_DOUBLE_EQ(p.limits.rom_si[1].lower_si, 0.1);
  EXPECT_DOUBLE_EQ(p.limits.max_linear_speed_m_s, 0.15);
  EXPECT_EQ(p.limits.max_angular_speed_rad_s, 0.0);
  EXPECT_EQ(p.schedule.sessions_per_week, 10u);
  EXPECT_EQ(p.schedule.start_utc_ns, *parse_date("2025-03-03"));
}

TEST(PlanExamples, SpindleTomlExampleUsesPresets) {
  auto doc = read_plan_document(read("deploy/clinic/plans/spindle-adl.toml"), PlanFormat::kToml);
  ASSERT_TRUE(doc) << describe(doc.error());
  auto c = check_plan(*doc, kSpindle, kNow);
  ASSERT_TRUE(c.ok()) << describe(c.errors);
  const Plan& p = *c.plan;
  ASSERT_EQ(p.blocks.size(), 6u);
  EXPECT_EQ(p.blocks[0].trajectory, Trajectory::kAdlProfile);
  EXPECT_EQ(p.blocks[0].adl_task, AdlTask::kJar);
  EXPECT_NEAR(p.blocks[0].rotation_amplitude_rad, deg_to_rad(35), 1e-12);  // the device's jar
  const auto cup = *adl_preset(AdlTask::kCup);
  EXPECT_DOUBLE_EQ(p.blocks[2].admittance_inertia_kgm2, cup.inertia_kgm2);
  EXPECT_DOUBLE_EQ(p.blocks[2].admittance_damping_Nms_rad, cup.damping_Nms_rad);
  EXPECT_NEAR(p.blocks[3].spring_stiffness_Nm_rad, 0.02 * 180 / kPi, 1e-12);
  EXPECT_NEAR(p.limits.max_angular_speed_rad_s, deg_to_rad(90), 1e-12);
  EXPECT_EQ(p.limits.max_linear_speed_m_s, 0.0);
  EXPECT_DOUBLE_EQ(p.limits.max_torque_Nm, 3.0);
  EXPECT_EQ(p.schedule.start_utc_ns, day_start(kNow));  // default: today
}

TEST(PlanExamples, JsonExampleIsValid) {
  auto doc = read_plan_document(read("deploy/clinic/plans/ulrr-short.json"), PlanFormat::kJson);
  ASSERT_TRUE(doc) << describe(doc.error());
  auto c = check_plan(*doc, kUlrr, kNow);
  ASSERT_TRUE(c.ok()) << describe(c.errors);
  EXPECT_EQ(c.plan->blocks.size(), 3u);
}

TEST(PlanExamples, DocumentRoundTripGivesThePlanBack) {
  for (const auto& [file, caps] : {std::pair{"deploy/clinic/plans/ulrr-passive-and-cooperative.toml", kUlrr},
                                   std::pair{"deploy/clinic/plans/spindle-adl.toml", kSpindle}}) {
    auto doc = read_plan_document(read(file), PlanFormat::kToml);
    ASSERT_TRUE(doc);
    auto c = check_plan(*doc, caps, kNow);
    ASSERT_TRUE(c.ok()) << describe(c.errors);
    auto again = check_plan(plan_to_document(*c.plan), caps, 0);
    ASSERT_TRUE(again.ok()) << describe(again.errors) << "\n" << plan_to_document(*c.plan).dump(2);
    ASSERT_EQ(again.plan->blocks.size(), c.plan->blocks.size());
    for (std::size_t i = 0; i < c.plan->blocks.size(); ++i) {
      const Block &a = c.plan->blocks[i], &b = again.plan->blocks[i];
      EXPECT_EQ(a.mode, b.mode);
      EXPECT_EQ(a.trajectory, b.trajectory);
      EXPECT_EQ(a.adl_task, b.adl_task);
      EXPECT_NEAR(a.rotation_amplitude_rad, b.rotation_amplitude_rad, 1e-9);
      EXPECT_NEAR(a.spring_stiffness_N_m, b.spring_stiffness_N_m, 1e-9);
      EXPECT_NEAR(a.admittance_damping_Nms_rad, b.admittance_damping_Nms_rad, 1e-9);
      EXPECT_EQ(a.repetitions, b.repetitions);
    }
    EXPECT_EQ(again.plan->schedule, c.plan->schedule);
    // The recheck helper agrees.
    EXPECT_TRUE(recheck_plan(*c.plan, caps).ok());
  }
}

TEST(PlanExamples, StorageRoundTripIsExact) {
  auto doc = read_plan_document(read("deploy/clinic/plans/spindle-adl.toml"), PlanFormat::kToml);
  auto c = check_plan(*doc, kSpindle, kNow);
  ASSERT_TRUE(c.ok());
  auto back = plan_from_storage(json::parse(plan_to_storage(*c.plan).dump()));
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(*back, *c.plan);
  EXPECT_FALSE(plan_from_storage(json::object()));
  json damaged = plan_to_storage(*c.plan);
  damaged["blocks"][0].erase("mode");
  EXPECT_FALSE(plan_from_storage(damaged));
}

// ---------------------------------------------------------------- limits

TEST(PlanLimits, PatientSpeedLimitBindsBlockSpeed) {
  json b = {{"mode", "passive_trajectory"}, {"trajectory", "square"}, {"speed_mm_s", 200}, {"repetitions", 3}};
  auto c = check_block(ulrr_doc(), b, kUlrr);
  ASSERT_FALSE(c.ok());
  const FieldError* e = find(c, "blocks[0].speed_mm_s");
  ASSERT_NE(e, nullptr) << describe(c.errors);
  EXPECT_THAT(e->message, HasSubstr("the patient's limits.max_speed_mm_s (150 mm/s)"));
  EXPECT_EQ(e->allowed, "[10, 150] mm/s");
  EXPECT_EQ(c.errors.size(), 1u) << describe(c.errors);
}

TEST(PlanLimits, DeviceSpeedLimitBindsPatientLimit) {
  json d = ulrr_doc();
  d["limits"]["max_speed_mm_s"] = 400;
  auto c = check_plan(d, kUlrr, kNow);
  const FieldError* e = find(c, "limits.max_speed_mm_s");
  ASSERT_NE(e, nullptr) << describe(c.errors);
  EXPECT_THAT(e->message, HasSubstr("exceeds the device maximum (250 mm/s)"));
  EXPECT_EQ(e->allowed, "[10, 250] mm/s");
}

TEST(PlanLimits, RangeOfMotionOutsideDeviceAndInverted) {
  json d = ulrr_doc();
  d["limits"]["rom_x_mm"] = json::array({-400, 150});
  d["limits"]["rom_z_mm"] = json::array({200, 100});
  auto c = check_plan(d, kUlrr, kNow);
  EXPECT_NE(find(c, "limits.rom_x_mm[0]"), nullptr) << describe(c.errors);
  EXPECT_EQ(find(c, "limits.rom_x_mm[0]")->allowed, "[-300, 300] mm");
  EXPECT_NE(find(c, "limits.rom_z_mm"), nullptr) << describe(c.errors);
  EXPECT_THAT(find(c, "limits.rom_z_mm")->message, HasSubstr("must be below upper bound"));
}

TEST(PlanLimits, ForceAndTorqueAgainstDevice) {
  json d = spindle_doc();
  d["limits"]["max_force_n"] = 100;
  d["limits"]["max_torque_nm"] = 9;
  auto c = check_plan(d, kSpindle, kNow);
  ASSERT_NE(find(c, "limits.max_force_n"), nullptr) << describe(c.errors);
  EXPECT_EQ(find(c, "limits.max_force_n")->allowed, "[1, 40] N");
  ASSERT_NE(find(c, "limits.max_torque_nm"), nullptr);
  EXPECT_EQ(find(c, "limits.max_torque_nm")->allowed, "[0.1, 7] Nm");
}

TEST(PlanLimits, DeviceInfoOverridesBuiltInLimits) {
  Device dev;
  dev.id = "ulrr-7";
  dev.model = DeviceModel::kUlrr;
  dev.report = DeviceReport{};
  dev.report->max_handle_force_N = 30.0;
  dev.report->ulrr_geometry_m = {0.315, 0.315, 0.385, 0.385, 0.05, 0.25};
  const DeviceCaps caps = device_caps(dev);
  EXPECT_THAT(caps.source, HasSubstr("DeviceInfo of ulrr-7"));
  auto c = check_plan(ulrr_doc(), caps, kNow);  // asks for 40 N and a lift down to 0 mm
  ASSERT_NE(find(c, "limits.max_force_n"), nullptr) << describe(c.errors);
  EXPECT_EQ(find(c, "limits.max_force_n")->allowed, "[1, 30] N");
  ASSERT_NE(find(c, "limits.rom_z_mm[0]"), nullptr) << describe(c.errors);
  EXPECT_EQ(find(c, "limits.rom_z_mm[0]")->allowed, "[50, 250] mm");
}

TEST(PlanLimits, SpindleRangeMustIncludeHome) {
  json d = spindle_doc();
  d["limits"]["rom_x_deg"] = json::array({10, 45});
  auto c = check_plan(d, kSpindle, kNow);
  ASSERT_NE(find(c, "limits.rom_x_deg"), nullptr) << describe(c.errors);
  EXPECT_THAT(find(c, "limits.rom_x_deg")->message, HasSubstr("home posture"));
}

TEST(PlanLimits, MissingLimitsAreNamed) {
  json d = ulrr_doc();
  d["limits"].erase("max_force_n");
  d["limits"].erase("rom_y_mm");
  auto c = check_plan(d, kUlrr, kNow);
  EXPECT_THAT(paths(c), ::testing::UnorderedElementsAre("limits.rom_y_mm", "limits.max_force_n"));
  d.erase("limits");
  c = check_plan(d, kUlrr, kNow);
  EXPECT_NE(find(c, "limits"), nullptr);
}

TEST(PlanLimits, TrajectoryMustFitPatientRangeOfMotion) {
  json d = ulrr_doc();
  d["limits"]["rom_y_mm"] = json::array({150, 380});
  // A 200 mm square reaches y = 420 mm: too far; the largest square is 160 mm.
  auto c = check_plan(d, kUlrr, kNow);
  const FieldError* e = find(c, "blocks[0].size_mm");
  ASSERT_NE(e, nullptr) << describe(c.errors);
  EXPECT_THAT(e->message, HasSubstr("the paper's size 200 mm"));
  EXPECT_THAT(e->message, HasSubstr("patient's limits.rom_x_mm / rom_y_mm"));
  EXPECT_EQ(e->allowed, "[50, 160] mm");
  d["blocks"][0]["size_mm"] = 160;
  EXPECT_TRUE(check_plan(d, kUlrr, kNow).ok()) << describe(check_plan(d, kUlrr, kNow).errors);
}

TEST(PlanLimits, TrajectoryStartOutsideRangeIsNamed) {
  json d = ulrr_doc();
  d["limits"]["rom_y_mm"] = json::array({250, 450});
  auto c = check_plan(d, kUlrr, kNow);
  const FieldError* e = find(c, "blocks[0].trajectory");
  ASSERT_NE(e, nullptr) << describe(c.errors);
  EXPECT_THAT(e->message, HasSubstr("starts at (0, 220) mm"));
}

TEST(PlanLimits, SpindleAmplitudeAgainstPatientRange) {
  json b = {{"mode", "passive_trajectory"}, {"adl_task", "pitcher"}, {"amplitude_deg", 60}, {"repetitions", 2}};
  auto c = check_block(spindle_doc(), b, kSpindle);  // pitcher tips about base X, patient +-45 deg
  const FieldError* e = find(c, "blocks[0].amplitude_deg");
  ASSERT_NE(e, nullptr) << describe(c.errors);
  EXPECT_THAT(e->message, HasSubstr("patient's range of motion about X"));
  EXPECT_EQ(e->allowed, "[5, 45] deg");
  // The preset amplitude (35 deg) is judged too when the field is left out.
  b.erase("amplitude_deg");
  json narrow = spindle_doc();
  narrow["limits"]["rom_x_deg"] = json::array({-30, 30});
  c = check_block(narrow, b, kSpindle);
  ASSERT_NE(find(c, "blocks[0].amplitude_deg"), nullptr) << describe(c.errors);
  EXPECT_THAT(find(c, "blocks[0].amplitude_deg")->message, HasSubstr("the preset 35 deg"));
}

TEST(PlanLimits, SpindleSpeedAgainstPatientLimit) {
  json b = {{"mode", "passive_trajectory"}, {"adl_task", "screwdriver"}, {"repetitions", 2}};
  auto c = check_block(spindle_doc(), b, kSpindle);  // preset 120 deg/s > patient 90
  ASSERT_NE(find(c, "blocks[0].speed_deg_s"), nullptr) << describe(c.errors);
  EXPECT_EQ(find(c, "blocks[0].speed_deg_s")->allowed, "[5, 90] deg/s");
}

// ---------------------------------------------------------------- modes

TEST(PlanModes, EveryModeOfEachModelHasAValidMinimalBlock) {
  const json ulrr_blocks = json::parse(R"([
    {"mode": "passive_trajectory", "trajectory": "arc", "repetitions": 1},
    {"mode": "cooperative_spring", "k_n_mm": 0.02, "duration_s": 60},
    {"mode": "admittance", "mass_kg": 3, "damping_n_s_mm": 0.05, "duration_s": 60},
    {"mode": "assist_as_needed", "trajectory": "circle", "gain": 0.3, "repetitions": 2},
    {"mode": "rom_assessment", "duration_s": 30}
  ])");
  const json spindle_blocks = json::parse(R"([
    {"mode": "passive_trajectory", "adl_task": "book", "amplitude_deg": 40, "repetitions": 1},
    {"mode": "cooperative_spring", "k_nm_deg": 0.05, "duration_s": 60},
    {"mode": "admittance", "adl_task": "ladle", "duration_s": 60},
    {"mode": "assist_as_needed", "adl_task": "jar", "gain": 1.0, "repetitions": 2},
    {"mode": "rom_assessment", "repetitions": 3}
  ])");
  for (const auto& b : ulrr_blocks) {
    auto c = check_block(ulrr_doc(), b, kUlrr);
    EXPECT_TRUE(c.ok()) << b.dump() << "\n" << describe(c.errors);
  }
  for (const auto& b : spindle_blocks) {
    auto c = check_block(spindle_doc(), b, kSpindle);
    EXPECT_TRUE(c.ok()) << b.dump() << "\n" << describe(c.errors);
  }
  // Admittance stiffness and the cooperative spring convert as documented.
  auto c = check_block(ulrr_doc(), ulrr_blocks[2], kUlrr);
  EXPECT_DOUBLE_EQ(c.plan->blocks[0].admittance_damping_Ns_m, 50.0);
  EXPECT_EQ(c.plan->blocks[0].admittance_stiffness_N_m, 0.0);
}

TEST(PlanModes, UnknownAndUnsupportedModes) {
  auto c = check_block(ulrr_doc(), {{"mode", "hold"}, {"repetitions", 1}}, kUlrr);
  ASSERT_NE(find(c, "blocks[0].mode"), nullptr);
  EXPECT_THAT(find(c, "blocks[0].mode")->allowed, HasSubstr("passive_trajectory"));
  c = check_block(ulrr_doc(), {{"repetitions", 1}}, kUlrr);
  ASSERT_NE(find(c, "blocks[0].mode"), nullptr);
  EXPECT_EQ(find(c, "blocks[0].mode")->message, "required");
}

TEST(PlanModes, TrajectoryMustSuitModeAndModel) {
  auto c = check_block(ulrr_doc(), {{"mode", "passive_trajectory"}, {"trajectory", "adl_profile"}, {"repetitions", 1}}, kUlrr);
  ASSERT_NE(find(c, "blocks[0].trajectory"), nullptr) << describe(c.errors);
  EXPECT_EQ(find(c, "blocks[0].trajectory")->allowed, "square, circle, arc, eight");
  c = check_block(ulrr_doc(), {{"mode", "passive_trajectory"}, {"repetitions", 1}}, kUlrr);
  EXPECT_NE(find(c, "blocks[0].trajectory"), nullptr);  // required on the ULRR
  c = check_block(ulrr_doc(), {{"mode", "cooperative_spring"}, {"trajectory", "square"}, {"k_n_mm", 0.02},
                               {"duration_s", 60}}, kUlrr);
  EXPECT_NE(find(c, "blocks[0].trajectory"), nullptr);
  c = check_block(spindle_doc(), {{"mode", "passive_trajectory"}, {"trajectory", "circle"}, {"adl_task", "jar"},
                                  {"repetitions", 1}}, kSpindle);
  EXPECT_NE(find(c, "blocks[0].trajectory"), nullptr);
  c = check_block(spindle_doc(), {{"mode", "passive_trajectory"}, {"adl_task", "kettle"}, {"repetitions", 1}}, kSpindle);
  ASSERT_NE(find(c, "blocks[0].adl_task"), nullptr);
  EXPECT_EQ(find(c, "blocks[0].adl_task")->allowed, "jar, ladle, pitcher, book, cup, screwdriver");
}

TEST(PlanModes, FieldsOfOtherModesAndModelsAreRefused) {
  json b = {{"mode", "passive_trajectory"}, {"trajectory", "square"}, {"repetitions", 1},
            {"k_n_mm", 0.02}, {"amplitude_deg", 10}, {"sped_mm_s", 100}};
  auto c = check_block(ulrr_doc(), b, kUlrr);
  ASSERT_NE(find(c, "blocks[0].k_n_mm"), nullptr);
  EXPECT_THAT(find(c, "blocks[0].k_n_mm")->message, HasSubstr("not used by mode passive_trajectory"));
  ASSERT_NE(find(c, "blocks[0].amplitude_deg"), nullptr);
  EXPECT_THAT(find(c, "blocks[0].amplitude_deg")->message, HasSubstr("SPINDLE field"));
  ASSERT_NE(find(c, "blocks[0].sped_mm_s"), nullptr);
  EXPECT_EQ(find(c, "blocks[0].sped_mm_s")->message, "unknown field");
  EXPECT_THAT(find(c, "blocks[0].sped_mm_s")->allowed, HasSubstr("speed_mm_s"));
  EXPECT_EQ(c.errors.size(), 3u) << describe(c.errors);
}

TEST(PlanModes, ParameterRangesPerMode) {
  struct Case {
    json block;
    std::string path;
    std::string allowed;
    bool spindle;
  };
  const std::vector<Case> cases = {
      {{{"mode", "cooperative_spring"}, {"k_n_mm", 2.0}, {"duration_s", 60}}, "blocks[0].k_n_mm", "[0.005, 0.5] N/mm", false},
      {{{"mode", "cooperative_spring"}, {"duration_s", 60}}, "blocks[0].k_n_mm", "a number in N/mm", false},
      {{{"mode", "admittance"}, {"mass_kg", 50}, {"damping_n_s_mm", 0.05}, {"duration_s", 60}}, "blocks[0].mass_kg",
       "[0.5, 20] kg", false},
      {{{"mode", "admittance"}, {"mass_kg", 2}, {"damping_n_s_mm", 1}, {"duration_s", 60}}, "blocks[0].damping_n_s_mm",
       "[0.005, 0.5] N s/mm", false},
      {{{"mode", "admittance"}, {"mass_kg", 2}, {"damping_n_s_mm", 0.05}, {"k_n_mm", -1}, {"duration_s", 60}},
       "blocks[0].k_n_mm", "[0, 0.5] N/mm", false},
      {{{"mode", "passive_trajectory"}, {"trajectory", "square"}, {"size_mm", 20}, {"repetitions", 1}},
       "blocks[0].size_mm", "[50, 230] mm", false},
      {{{"mode", "assist_as_needed"}, {"trajectory", "square"}, {"gain", 1.5}, {"repetitions", 1}}, "blocks[0].gain",
       "[0, 1]", false},
      {{{"mode", "assist_as_needed"}, {"trajectory", "square"}, {"gain", 0}, {"repetitions", 1}}, "blocks[0].gain",
       "(0, 1]", false},
      {{{"mode", "assist_as_needed"}, {"trajectory", "square"}, {"gain", 0.5}, {"deadband_mm", 80}, {"repetitions", 1}},
       "blocks[0].deadband_mm", "[0, 50] mm", false},
      {{{"mode", "cooperative_spring"}, {"k_nm_deg", 1.0}, {"duration_s", 60}}, "blocks[0].k_nm_deg",
       "[0.001, 0.2] Nm/deg", true},
      {{{"mode", "admittance"}, {"adl_task", "cup"}, {"inertia_kg_m2", 1.0}, {"duration_s", 60}},
       "blocks[0].inertia_kg_m2", "[0.0005, 0.05] kg m^2", true},
      {{{"mode", "admittance"}, {"adl_task", "cup"}, {"damping_nm_s_deg", 0.5}, {"duration_s", 60}},
       "blocks[0].damping_nm_s_deg", "[0.0001, 0.02] Nm s/deg", true},
      {{{"mode", "rom_assessment"}, {"repetitions", 1000}}, "blocks[0].repetitions", "[1, 500]", false},
      {{{"mode", "rom_assessment"}, {"duration_s", 5}}, "blocks[0].duration_s", "[10, 3600] s", false},
      {{{"mode", "rom_assessment"}, {"duration_s", 60}, {"rest_s", 900}}, "blocks[0].rest_s", "[0, 600] s", false},
  };
  for (const auto& k : cases) {
    auto c = check_block(k.spindle ? spindle_doc() : ulrr_doc(), k.block, k.spindle ? kSpindle : kUlrr);
    const FieldError* e = find(c, k.path);
    ASSERT_NE(e, nullptr) << k.block.dump() << "\n" << describe(c.errors);
    EXPECT_EQ(e->allowed, k.allowed) << k.block.dump() << ": " << e->message;
    EXPECT_FALSE(c.plan.has_value());
  }
}

TEST(PlanModes, DoseNeedsExactlyOneOfRepetitionsAndDuration) {
  auto c = check_block(ulrr_doc(), {{"mode", "rom_assessment"}}, kUlrr);
  ASSERT_NE(find(c, "blocks[0].repetitions"), nullptr);
  c = check_block(ulrr_doc(), {{"mode", "rom_assessment"}, {"repetitions", 2}, {"duration_s", 30}}, kUlrr);
  ASSERT_NE(find(c, "blocks[0].duration_s"), nullptr);
  EXPECT_THAT(find(c, "blocks[0].duration_s")->message, HasSubstr("not both"));
  c = check_block(ulrr_doc(), {{"mode", "rom_assessment"}, {"repetitions", 2.5}}, kUlrr);
  ASSERT_NE(find(c, "blocks[0].repetitions"), nullptr);
  EXPECT_THAT(find(c, "blocks[0].repetitions")->message, HasSubstr("whole number"));
}

TEST(PlanModes, EveryOffendingFieldIsReported) {
  json d = ulrr_doc();
  d["limits"]["max_force_n"] = 500;
  d["schedule"]["sessions_per_week"] = 0;
  d["blocks"] = json::parse(R"([
    {"mode": "passive_trajectory", "trajectory": "square", "speed_mm_s": 300, "repetitions": 1},
    {"mode": "cooperative_spring", "k_n_mm": 9, "duration_s": 60},
    {"mode": "admittance", "mass_kg": "heavy", "damping_n_s_mm": 0.05, "duration_s": 99999}
  ])");
  auto c = check_plan(d, kUlrr, kNow);
  EXPECT_THAT(paths(c), ::testing::UnorderedElementsAre("limits.max_force_n", "schedule.sessions_per_week",
                                                        "blocks[0].speed_mm_s", "blocks[1].k_n_mm",
                                                        "blocks[2].mass_kg", "blocks[2].duration_s"))
      << describe(c.errors);
  EXPECT_FALSE(c.plan.has_value());
}

// ---------------------------------------------------------------- schedule, notes

TEST(PlanSchedule, Rules) {
  json d = ulrr_doc();
  d["schedule"] = {{"sessions_per_day", 3}, {"sessions_per_week", 2}, {"start_date", "2025-02-30"}};
  auto c = check_plan(d, kUlrr, kNow);
  ASSERT_NE(find(c, "schedule.sessions_per_week"), nullptr) << describe(c.errors);
  EXPECT_THAT(find(c, "schedule.sessions_per_week")->message, HasSubstr("sessions_per_day"));
  EXPECT_NE(find(c, "schedule.start_date"), nullptr);
  d["schedule"] = {{"sessions_per_day", 1}, {"sessions_per_week", 8}};
  c = check_plan(d, kUlrr, kNow);
  ASSERT_NE(find(c, "schedule.sessions_per_week"), nullptr);
  EXPECT_EQ(find(c, "schedule.sessions_per_week")->allowed, "[1, 7]");
  d["schedule"] = {{"sessions_per_day", 1}, {"sessions_per_week", 5}, {"start_date", "2025-03-10"},
                   {"end_date", "2025-03-01"}};
  c = check_plan(d, kUlrr, kNow);
  EXPECT_NE(find(c, "schedule.end_date"), nullptr);
  d["schedule"]["end_date"] = "2025-04-30";
  c = check_plan(d, kUlrr, kNow);
  ASSERT_TRUE(c.ok()) << describe(c.errors);
  EXPECT_EQ(c.plan->schedule.end_utc_ns, *parse_date("2025-05-01"));
  EXPECT_EQ(plan_to_document(*c.plan)["schedule"]["end_date"], "2025-04-30");
}

TEST(PlanSchedule, NotesAndBlockCount) {
  json d = ulrr_doc();
  d["notes"] = std::string(513, 'x');
  EXPECT_NE(find(check_plan(d, kUlrr, kNow), "notes"), nullptr);
  d = ulrr_doc();
  d["blocks"] = json::array();
  EXPECT_NE(find(check_plan(d, kUlrr, kNow), "blocks"), nullptr);
  json many = json::array();
  for (int i = 0; i < 33; ++i) many.push_back({{"mode", "rom_assessment"}, {"duration_s", 10}});
  d["blocks"] = many;
  auto c = check_plan(d, kUlrr, kNow);
  ASSERT_NE(find(c, "blocks"), nullptr);
  EXPECT_EQ(find(c, "blocks")->allowed, "at most 32 blocks");
}

// ---------------------------------------------------------------- device, files

TEST(PlanDevice, UnknownModelAndMismatch) {
  auto c = check_plan(ulrr_doc(), default_caps(DeviceModel::kUnknown), kNow);
  ASSERT_EQ(c.errors.size(), 1u);
  EXPECT_THAT(c.errors[0].message, HasSubstr("model is unknown"));
  json d = ulrr_doc();
  d["model"] = "ulrr";
  c = check_plan(d, kSpindle, kNow);
  ASSERT_EQ(c.errors.size(), 1u);
  EXPECT_EQ(c.errors[0].path, "model");
  EXPECT_THAT(c.errors[0].message, HasSubstr("device is a spindle"));
  d["model"] = "exoskeleton";
  EXPECT_EQ(check_plan(d, kSpindle, kNow).errors.at(0).path, "model");
}

TEST(PlanDevice, UlrrFieldsOnSpindleAreNamed) {
  auto c = check_plan(ulrr_doc(), kSpindle, kNow);
  ASSERT_NE(find(c, "limits.rom_x_mm"), nullptr) << describe(c.errors);
  EXPECT_THAT(find(c, "limits.rom_x_mm")->message, HasSubstr("ULRR field"));
  EXPECT_NE(find(c, "limits.rom_x_deg"), nullptr);  // and the missing SPINDLE one
}

TEST(PlanFiles, TomlSyntaxErrorNamesLine) {
  auto r = read_plan_document("model = \"ulrr\"\n[limits\nmax_force_n = 4\n", PlanFormat::kToml);
  ASSERT_FALSE(r);
  ASSERT_EQ(r.error().size(), 1u);
  EXPECT_THAT(r.error()[0].message, HasSubstr("TOML syntax error at line 2"));
  // Duplicate keys are syntax errors in TOML.
  EXPECT_FALSE(read_plan_document("a = 1\na = 2\n", PlanFormat::kToml));
}

TEST(PlanFiles, JsonSyntaxErrorsAndDuplicates) {
  auto r = read_plan_document("{\n  \"limits\": {,}\n}", PlanFormat::kJson);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error()[0].message, HasSubstr("JSON syntax error at line 2"));
  r = read_plan_document(R"({"notes": "a", "notes": "b"})", PlanFormat::kJson);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error()[0].message, HasSubstr("\"notes\" appears twice"));
  r = read_plan_document("[1, 2]", PlanFormat::kJson);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error()[0].message, HasSubstr("must be a table/object"));
  r = read_plan_document(std::string(kMaxPlanBytes + 1, ' '), PlanFormat::kJson);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error()[0].allowed, HasSubstr("at most"));
  EXPECT_FALSE(read_plan_document("", PlanFormat::kJson));
}

TEST(PlanFiles, WrongTypesAreNamed) {
  auto doc = read_plan_document(R"(
blocks = "many"
[limits]
rom_x_mm = [-150]
rom_y_mm = "wide"
rom_z_mm = [0, "high"]
max_speed_mm_s = true
max_force_n = 40
[schedule]
sessions_per_day = 1
sessions_per_week = 5
start_date = 07:30:00
)",
                                PlanFormat::kToml);
  ASSERT_TRUE(doc) << describe(doc.error());
  auto c = check_plan(*doc, kUlrr, kNow);
  EXPECT_THAT(paths(c), ::testing::UnorderedElementsAre("blocks", "limits.rom_x_mm", "limits.rom_y_mm",
                                                        "limits.rom_z_mm[1]", "limits.max_speed_mm_s",
                                                        "schedule.start_date"))
      << describe(c.errors);
}

TEST(PlanFiles, UnknownTopLevelFields) {
  json d = ulrr_doc();
  d["therapist"] = "x";
  d["plan_format"] = 2;
  auto c = check_plan(d, kUlrr, kNow);
  EXPECT_THAT(paths(c), ::testing::UnorderedElementsAre("therapist", "plan_format"));
}

// ---- hostile documents: refused by the limits (device/core/document_limits.hpp)
// with a named error, before anything recursive sees them.

std::string deep_json_plan(std::size_t depth) {
  return "{\"limits\": " + std::string(depth, '[') + std::string(depth, ']') + "}";
}
std::string deep_toml_plan(std::size_t parts) {
  std::string s = "model = \"ulrr\"\n";
  for (std::size_t i = 0; i < parts; ++i) s += i ? ".a" : "a";
  return s + " = 1\n";
}

TEST(PlanHostile, DeepJsonIsRefusedWithItsPath) {
  auto r = read_plan_document(deep_json_plan(100000), PlanFormat::kJson);
  ASSERT_FALSE(r);
  ASSERT_EQ(r.error().size(), 1u);
  EXPECT_THAT(r.error()[0].message, HasSubstr("line 1, column 27: nested deeper than 16 levels"));
  EXPECT_THAT(r.error()[0].path, ::testing::StartsWith("limits[0][0]"));
}

TEST(PlanHostile, DeepTomlDottedKeysAreRefusedWithTheirLine) {
  auto r = read_plan_document(deep_toml_plan(100000), PlanFormat::kToml);  // crashed toml++ (stack)
  ASSERT_FALSE(r);
  ASSERT_EQ(r.error().size(), 1u);
  EXPECT_THAT(r.error()[0].message, HasSubstr("line 2, column 1: nested deeper than 16 levels"));
  EXPECT_TRUE(read_plan_document(deep_toml_plan(15), PlanFormat::kToml));
}

TEST(PlanHostile, NumberBeyondDoubleRangeNamesTheField) {
  const std::string text = read("deploy/clinic/plans/ulrr-short.json");
  const auto at = text.find("\"speed_mm_s\": 100");
  ASSERT_NE(at, std::string::npos);
  std::string bad = text;
  bad.replace(at, 17, "\"speed_mm_s\": 1e400");
  auto r = read_plan_document(bad, PlanFormat::kJson);  // threw json::out_of_range (not a parse_error)
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error()[0].path, "blocks[0].speed_mm_s");
  EXPECT_THAT(r.error()[0].message, HasSubstr("the number 1e400 is outside the range of a double"));
  EXPECT_THAT(r.error()[0].message, ::testing::StartsWith("line "));
  // TOML: toml++ names the line itself.
  auto t = read_plan_document("[limits]\nmax_force_n = 1e400\n", PlanFormat::kToml);
  ASSERT_FALSE(t);
  EXPECT_THAT(t.error()[0].message, HasSubstr("line 2"));
}

TEST(PlanHostile, InvalidUtf8IsNamedAndTheMessageIsUtf8) {
  for (PlanFormat f : {PlanFormat::kJson, PlanFormat::kToml}) {
    const std::string text = f == PlanFormat::kJson ? "{\"notes\": \"caf\xC3\"}" : "notes = \"caf\xC3\"\n";
    auto r = read_plan_document(text, f);
    ASSERT_FALSE(r);
    EXPECT_EQ(r.error()[0].path, "notes") << to_string(f);
    EXPECT_THAT(r.error()[0].message, HasSubstr("invalid UTF-8 (byte 0xC3)")) << to_string(f);
    // The error goes into JSON responses: it must dump.
    EXPECT_NO_THROW((void)to_json(r.error()).dump()) << to_string(f);
  }
}

// Found by fuzz_plan_reader: nlohmann's syntax error quotes the bytes it
// read, and may stop inside a character: the message must stay UTF-8.
TEST(PlanHostile, SyntaxErrorsAfterAMultibyteCharacterStayUtf8) {
  auto r = read_plan_document("{\"notes\": \"x\",\n \xC3\x97}", PlanFormat::kJson);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error()[0].message, HasSubstr("JSON syntax error at line 2"));
  EXPECT_TRUE(doc::check_utf8(r.error()[0].message)) << r.error()[0].message;
  EXPECT_NO_THROW((void)to_json(r.error()).dump());
}

TEST(PlanHostile, LongStringsAndArraysAreRefused) {
  auto r = read_plan_document("{\"notes\": \"" + std::string(20000, 'x') + "\"}", PlanFormat::kJson);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error()[0].path, "notes");
  EXPECT_THAT(r.error()[0].message, HasSubstr("a string longer than 16384 bytes"));
  std::string many = "blocks = [";
  for (int i = 0; i < 1001; ++i) many += "1,";
  r = read_plan_document(many + "]\n", PlanFormat::kToml);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error()[0].message, HasSubstr("more than 1000 elements"));
}

TEST(PlanHostile, CheckPlanRefusesADeepDocumentBuiltElsewhere) {
  json d = ulrr_doc();
  json* cur = &d["extra"];
  for (int i = 0; i < 100000; ++i) cur = &((*cur)["a"] = json::object());
  auto c = check_plan(d, kUlrr, kNow);
  ASSERT_FALSE(c.ok());
  ASSERT_EQ(c.errors.size(), 1u);
  EXPECT_THAT(c.errors[0].path, ::testing::StartsWith("extra.a.a"));
  EXPECT_THAT(c.errors[0].message, HasSubstr("nested deeper than 16 levels"));
}

TEST(PlanFormats, Names) {
  EXPECT_EQ(plan_format_from_path("a/b.toml"), PlanFormat::kToml);
  EXPECT_EQ(plan_format_from_path("b.json"), PlanFormat::kJson);
  EXPECT_FALSE(plan_format_from_path("b.yaml"));
  EXPECT_EQ(parse_plan_format("toml"), PlanFormat::kToml);
}

TEST(PlanSchema, EveryAdvertisedFieldIsAccepted) {
  for (const DeviceCaps& caps : {kUlrr, kSpindle}) {
    const json s = plan_schema(caps);
    ASSERT_EQ(s["modes"].size(), 5u);
    for (const auto& m : s["modes"]) {
      std::vector<std::string> keys;
      for (const auto& f : m["fields"]) keys.push_back(f["key"]);
      EXPECT_THAT(keys, ::testing::Contains("rest_s"));
    }
    EXPECT_GE(s["limits"].size(), 5u);
  }
}

TEST(Dates, ParseAndFormat) {
  EXPECT_EQ(format_date(*parse_date("2024-02-29")), "2024-02-29");
  EXPECT_FALSE(parse_date("2023-02-29"));
  EXPECT_FALSE(parse_date("2023-13-01"));
  EXPECT_FALSE(parse_date("23-01-01"));
  EXPECT_EQ(format_utc(*parse_date("2025-03-03") + 3'723'004'000'000), "2025-03-03T01:02:03.004Z");
  EXPECT_EQ(format_utc(0), "");
}

// Found by fuzz_plan_reader (UBSan): years past 2261 overflowed int64 nanoseconds.
TEST(Dates, YearsBeyondInt64NanosecondsAreRefused) {
  EXPECT_EQ(format_date(*parse_date("2261-12-31")), "2261-12-31");
  EXPECT_FALSE(parse_date("2262-01-01"));
  EXPECT_FALSE(parse_date("9999-12-31"));
  json d = ulrr_doc();
  d["schedule"]["start_date"] = "7622-01-01";
  auto c = check_plan(d, kUlrr, kNow);
  ASSERT_EQ(c.errors.size(), 1u) << describe(c.errors);
  EXPECT_EQ(c.errors[0].path, "schedule.start_date");
}

}  // namespace
}  // namespace rehab::prescription
