// TOML bus configuration: the shipped deploy/canopen files and error messages.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <string>

#include "device/canopen/config.hpp"

using namespace rehab::canopen;

namespace {
std::string source_dir() {
  const char* d = std::getenv("REHAB_SOURCE_DIR");
  return d ? d : REHAB_TEST_SOURCE_DIR;
}

const char* kMinimal = R"(
robot = "test"
[bus]
interface = "vcan0"
sync_period_ms = 2
[[drive]]
joint = "a"
node_id = 4
counts_per_rev = 4096
gear_ratio = 1
rated_torque_Nm = 0.5
position_min_deg = -90
position_max_deg = 90
max_velocity_deg_s = 180
max_torque_Nm = 5
)";

std::string with(const std::string& line) { return std::string(kMinimal) + line + "\n"; }

std::string err(const std::string& text) {
  auto r = parse_bus_config(text, "t.toml");
  EXPECT_FALSE(r) << "expected an error";
  return r ? std::string() : r.error().message;
}
}  // namespace

TEST(CanopenConfig, UlrrFile) {
  auto c = load_bus_config(source_dir() + "/deploy/canopen/ulrr.toml");
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->robot, "ulrr");
  EXPECT_EQ(c->interface, "can0");
  EXPECT_EQ(c->sync_period.count(), 1000);
  ASSERT_EQ(c->drives.size(), 3u);
  const auto& d1 = c->drives[0];
  EXPECT_EQ(d1.joint, "drive_unit_1");
  EXPECT_EQ(d1.node, 1);
  EXPECT_EQ(d1.mode, cia402::Mode::interpolated_position);
  EXPECT_EQ(d1.counts_per_rev, 10000);
  EXPECT_EQ(d1.gear_ratio, 30);
  EXPECT_NEAR(d1.max_velocity, 2.0, 1e-3);  // 114.6 deg/s
  EXPECT_EQ(d1.cycle_period.count(), 1000);
  const auto& lift = c->drives[2];
  EXPECT_EQ(lift.kind, AxisKind::linear);
  EXPECT_EQ(lift.gear_ratio, 3);
  EXPECT_NEAR(lift.lead_m, 0.020, 1e-12);
  EXPECT_NEAR(lift.position_max, 0.305, 1e-12);
  EXPECT_NEAR(lift.max_effort, 3000, 1e-12);
  Scaling s(lift);
  EXPECT_NEAR(s.position(30000), 0.020, 1e-12);  // 3 motor revs = one screw rev = 20 mm
  EXPECT_LT(estimated_bus_load(*c), 0.80);
  EXPECT_EQ(c->master_node_id, 127);
  EXPECT_EQ(c->master_heartbeat.count(), 20);
  EXPECT_EQ(d1.master_heartbeat_timeout.count(), 100);
}

TEST(CanopenConfig, SpindleFile) {
  auto c = load_bus_config(source_dir() + "/deploy/canopen/spindle.toml");
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->robot, "spindle");
  ASSERT_EQ(c->drives.size(), 3u);
  for (const auto& d : c->drives) {
    EXPECT_EQ(d.mode, cia402::Mode::cyclic_sync_position);
    EXPECT_EQ(d.counts_per_rev, 16384);
    EXPECT_LE(d.max_effort, 7.34);
  }
}

TEST(CanopenConfig, Minimal) {
  auto c = parse_bus_config(kMinimal, "t.toml");
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->sync_period.count(), 2000);
  EXPECT_EQ(c->drives[0].cycle_period.count(), 2000);
  EXPECT_NEAR(c->drives[0].position_min, -M_PI / 2, 1e-12);
  EXPECT_EQ(c->drives[0].heartbeat_producer.count(), 20);
}

TEST(CanopenConfig, ErrorsNameTheKey) {
  EXPECT_NE(err(with("gear = 3")).find("t.toml: drive[1] 'a': unknown key 'gear'"), std::string::npos)
      << err(with("gear = 3"));
  std::string t = kMinimal;
  t.replace(t.find("gear_ratio = 1"), 14, "gear_ratio = 0");
  EXPECT_NE(err(t).find("gear_ratio must be > 0"), std::string::npos) << err(t);
  t = kMinimal;
  t.replace(t.find("gear_ratio = 1"), 14, "gear_ratio = \"x\"");
  EXPECT_NE(err(t).find("'a': gear_ratio must be a number"), std::string::npos) << err(t);
  t = kMinimal;
  t.replace(t.find("node_id = 4"), 11, "node_id = 200");
  EXPECT_NE(err(t).find("node_id must be 1..127"), std::string::npos) << err(t);
  t = kMinimal;
  t.replace(t.find("counts_per_rev = 4096\n"), 22, "");
  EXPECT_NE(err(t).find("counts_per_rev is missing"), std::string::npos) << err(t);
  EXPECT_NE(err(with("mode = \"velocity\"")).find("mode must be"), std::string::npos);
  EXPECT_NE(err(with("lead_mm = 5")).find("lead_mm only applies to a linear axis"), std::string::npos);
  EXPECT_NE(err(with("position_min_mm = 5")).find("position_min_mm does not fit a rotary axis"), std::string::npos);
  EXPECT_NE(err(with("direction = 0")).find("direction must be 1 or -1"), std::string::npos);
  EXPECT_NE(err(with("master_heartbeat_timeout_ms = 20")).find("must exceed [bus] master_heartbeat_ms"),
            std::string::npos);
  {
    std::string m = kMinimal;
    m.replace(m.find("node_id = 4"), 11, "node_id = 127");
    EXPECT_NE(err(m).find("is the master's"), std::string::npos) << err(m);
  }
  EXPECT_NE(err(with("heartbeat_timeout_ms = 10")).find("heartbeat_timeout_ms must exceed heartbeat_ms"),
            std::string::npos);
  std::string dup = kMinimal;
  std::string block = dup.substr(dup.find("[[drive]]"));
  block.replace(block.find("\"a\""), 3, "\"b\"");
  EXPECT_NE(err(dup + block).find("drive[2] node_id 4 used twice"), std::string::npos) << err(dup + block);
  EXPECT_NE(err("robot = 1\n").find("t.toml: robot must be a string"), std::string::npos);
  EXPECT_NE(err("robot = \"x\"\n").find("no [[drive]] tables"), std::string::npos);
  EXPECT_NE(err("robot = \"x\"\nbogus = 1\n[[drive]]\n").find("drive[1] joint is missing"), std::string::npos)
      << err("robot = \"x\"\nbogus = 1\n[[drive]]\n");
  std::string bus = kMinimal;
  bus.replace(bus.find("sync_period_ms = 2"), 18, "sync_period_ms = 0.01");
  EXPECT_NE(err(bus).find("[bus] sync_period_ms must be 0.1..255"), std::string::npos) << err(bus);
  bus = kMinimal;
  bus.replace(bus.find("sync_period_ms = 2"), 18, "sync_rate = 2");
  EXPECT_NE(err(bus).find("[bus] unknown key 'sync_rate'"), std::string::npos) << err(bus);
  // Syntax errors carry line and column.
  EXPECT_NE(err("robot = \n").find("t.toml:1:"), std::string::npos) << err("robot = \n");
  EXPECT_NE(load_bus_config("/nonexistent/x.toml").error().message.find("cannot read"), std::string::npos);
}

TEST(CanopenConfig, BusLoadIsChecked) {
  std::string t = kMinimal;
  t.replace(t.find("sync_period_ms = 2"), 18, "sync_period_ms = 0.1");
  EXPECT_NE(err(t).find("estimated cyclic bus load"), std::string::npos) << err(t);
}

// An over-deep bus configuration is refused with its line (it overflowed
// the stack in toml++ before the limits of device/core/document_limits.hpp).
TEST(CanopenConfig, OverDeepTomlIsRefused) {
  std::string text = kMinimal;
  for (int i = 0; i < 100000; ++i) text += i ? ".a" : "\na";
  auto r = parse_bus_config(text + " = 1\n", "t.toml");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("t.toml: line "), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("nested deeper than 16 levels"), std::string::npos) << r.error().message;
}
