#pragma once
// ClinicStore conformance: the behaviour every ClinicStore implementation
// shows (audit, optimistic versions, identity apart, assignments, delivery,
// sessions, restarts, failed writes). The cases are in store_conformance.cpp,
// written once; each backend's test binary instantiates them:
//   test_sqlite_store (unit, also under ASan):        SQLite
//   test_prescription_pg_store (label pg, a server):  PostgreSQL
#include <functional>
#include <memory>
#include <ostream>
#include <string>

#include <gtest/gtest.h>

#include "clinic/prescription/plan.hpp"
#include "clinic/prescription/store.hpp"

namespace rehab::prescription::conformance {

// One empty site of one backend; each open() is a new connection to it.
class Site {
 public:
  virtual ~Site() = default;
  virtual std::unique_ptr<ClinicStore> open() = 0;
};

struct Backend {
  std::string name;                            // test name suffix: "sqlite", "postgresql"
  std::function<std::unique_ptr<Site>()> site;  // a fresh site per test
};
inline void PrintTo(const Backend& b, std::ostream* os) { *os << b.name; }

inline ChangeContext ctx(const std::string& who, std::int64_t t = 1'000) { return {who, t}; }

inline AuditFilter by_entity(const std::string& type, const std::string& id) {
  AuditFilter f;
  f.entity_type = type;
  f.entity_id = id;
  return f;
}

inline Plan sample_plan(double speed_m_s = 0.1) {
  Plan p;
  p.model = DeviceModel::kUlrr;
  p.limits.rom_si = {AxisRange{-0.15, 0.15}, AxisRange{0.1, 0.45}, AxisRange{0, 0.2}};
  p.limits.max_linear_speed_m_s = 0.15;
  p.limits.max_force_N = 40;
  p.schedule = {1, 5, 0, 0};
  Block b;
  b.mode = Mode::kPassiveTrajectory;
  b.trajectory = Trajectory::kSquare;
  b.path_size_m = 0.2;
  b.path_speed_m_s = speed_m_s;
  b.repetitions = 3;
  p.blocks = {b};
  return p;
}

// One therapist, one patient, one ULRR device.
inline void seed(ClinicStore& s) {
  EXPECT_TRUE(s.add_therapist({"alice", "Alice A.", Role::kAdmin, "$argon2id$fake"}, ctx("local:root")));
  Patient p;
  p.id = "p-001";
  p.alias = "left hemiparesis";
  EXPECT_TRUE(s.add_patient(p, std::nullopt, ctx("therapist:alice")));
  EXPECT_TRUE(s.register_device({"ulrr-1", DeviceModel::kUlrr, "SN-1"}, ctx("therapist:alice")));
}

inline NewVersion first_version(const std::string& id = "rx-1") {
  NewVersion v;
  v.new_id = id;
  v.patient_id = "p-001";
  v.device_id = "ulrr-1";
  v.therapist_id = "alice";
  v.plan = sample_plan();
  v.source_format = "toml";
  v.source_text = "# plan";
  return v;
}

class Conformance : public ::testing::TestWithParam<Backend> {
 protected:
  void SetUp() override { site_ = GetParam().site(); }
  void TearDown() override { site_.reset(); }
  std::unique_ptr<ClinicStore> open() { return site_->open(); }
  std::unique_ptr<ClinicStore> seeded() {
    auto s = open();
    seed(*s);
    return s;
  }

 private:
  std::unique_ptr<Site> site_;
};

// INSTANTIATE_TEST_SUITE_P(Backends, Conformance, ::testing::Values(backend), name_of)
inline std::string name_of(const ::testing::TestParamInfo<Backend>& p) { return p.param.name; }

}  // namespace rehab::prescription::conformance
