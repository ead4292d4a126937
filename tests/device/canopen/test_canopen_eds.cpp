// CiA 306 EDS / DCF: the parser (sections, object and data types, access
// types, defaults, limits, PDO mapping entries, every error with its line),
// the shipped EDS of the simulated drive against that drive's dictionary,
// and node configurations checked against an EDS before they are written.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "device/canopen/cia402_axis.hpp"
#include "device/canopen/config.hpp"
#include "device/canopen/eds.hpp"
#include "device/canopen/embedded_configs.hpp"
#include "device/canopen/sim_drive.hpp"
#include "device/canopen/virtual_can.hpp"

using namespace rehab::canopen;
namespace can = rehab::can;

namespace {

std::string source_dir() {
  const char* s = std::getenv("REHAB_SOURCE_DIR");
  return s ? s : REHAB_TEST_SOURCE_DIR;
}

std::string shipped_text() {
  std::ifstream in(source_dir() + "/deploy/canopen/rehab-simdrive.eds");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A small EDS: one RECORD, one VAR, one mapping (the templates of the error cases).
const char* kSmall = R"(; a test device
[DeviceInfo]
VendorName=Test
VendorNumber=0x12
ProductName=T
ProductNumber=7

[MandatoryObjects]
SupportedObjects=2
1=0x1000
2=0x1A00

[OptionalObjects]
SupportedObjects=1
1=0x6041

[1000]
ParameterName=Device type
ObjectType=0x7
DataType=0x0007
AccessType=const
DefaultValue=0x00020192
PDOMapping=0

[1A00]
ParameterName=TPDO1 mapping
ObjectType=0x9
SubNumber=2

[1A00sub0]
ParameterName=Count
DataType=0x0005
AccessType=rw
DefaultValue=1

[1A00sub1]
ParameterName=Entry 1
DataType=0x0007
AccessType=rw
DefaultValue=0x60410010

[6041]
ParameterName=Statusword
DataType=0x0006
AccessType=ro
PDOMapping=1
)";

std::string err(const std::string& text) {
  auto e = parse_eds(text, "t.eds");
  return e ? std::string("(parsed)") : e.error().message;
}
std::string with(std::string text, const std::string& from, const std::string& to) {
  const auto p = text.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  if (p != std::string::npos) text.replace(p, from.size(), to);
  return text;
}

}  // namespace

TEST(Eds, SmallFileParses) {
  auto e = parse_eds(kSmall, "t.eds");
  ASSERT_TRUE(e) << e.error().message;
  EXPECT_EQ(e->vendor_name, "Test");
  EXPECT_EQ(e->vendor_number, 0x12u);
  EXPECT_EQ(e->product_number, 7u);
  EXPECT_EQ(e->objects.size(), 3u);
  const EdsEntry* sw = e->find(0x6041, 0);
  ASSERT_NE(sw, nullptr);
  EXPECT_EQ(sw->data_type, 0x0006);
  EXPECT_EQ(data_type_name(sw->data_type), "UNSIGNED16");
  EXPECT_EQ(sw->access, EdsAccess::ro);
  EXPECT_TRUE(sw->pdo_mapping);
  EXPECT_EQ(sw->line, 42);  // its section header
  EXPECT_EQ(e->object(0x1A00)->type, EdsObjectType::record);
  EXPECT_EQ(e->find(0x1A00, 1)->default_value, 0x60410010);
  EXPECT_EQ(e->find(0x1000, 0)->default_value, 0x00020192);
  EXPECT_FALSE(e->dcf);
}

TEST(Eds, EveryErrorNamesTheFileAndLine) {
  const std::string s = kSmall;
  struct Case {
    std::string text, expect;
  };
  const std::vector<Case> cases = {
      {with(s, "AccessType=ro", "AccessType=read"), "t.eds:45: [6041] AccessType 'read' is not ro, wo, rw, rwr, rww or const"},
      {with(s, "DataType=0x0006", "DataType=0x0099"), "t.eds:44: [6041] DataType '0x0099' is not a CANopen data type"},
      {with(s, "DefaultValue=1\n", "DefaultValue=300\n"), "t.eds:34: [1A00sub0] DefaultValue '300' is not a UNSIGNED8 value"},
      {with(s, "ObjectType=0x9", "ObjectType=0x4"), "t.eds:27: [1A00] ObjectType '0x4' is not"},
      {with(s, "SubNumber=2", "SubNumber=3"), "t.eds:28: [1A00] SubNumber=3 but 2 sub-index sections"},
      {with(s, "PDOMapping=1", "PDOMapping=0"), "t.eds:36: [1A00sub1] mapping 0x60410010 maps 0x6041:0, whose PDOMapping is 0 (line 42)"},
      {with(s, "0x60410010", "0x60410020"), "t.eds:36: [1A00sub1] mapping 0x60410020: 32 bits, but 0x6041:0 is UNSIGNED16"},
      {with(s, "0x60410010", "0x60420010"), "t.eds:36: [1A00sub1] mapping 0x60420010 names 0x6042:0, which is not in this EDS"},
      {with(s, "1=0x6041\n", "1=0x6042\n"), "t.eds:42: [6041]: object 0x6041 is not in any object list"},
      {with(s, "2=0x1A00\n", "2=0x1A00\n3=0x6060\n"), "t.eds:12: [MandatoryObjects] key '3' is not an entry 1..2"},
      {with(with(s, "SupportedObjects=2\n1=0x1000\n2=0x1A00", "SupportedObjects=3\n1=0x1000\n2=0x1A00\n3=0x1008"), "x", "x"), "t.eds:12: object 0x1008 is listed but has no section [1008]"},
      {with(s, "SupportedObjects=1", "SupportedObjects=2"), "t.eds:13: [OptionalObjects] SupportedObjects=2 but entry 2 is missing"},
      {with(s, "[6041]", "[6041]\nParameterName=again"), "t.eds:44: [6041] ParameterName appears twice (first at line 43)"},
      {with(s, "[1A00sub1]", "[1000]"), "t.eds:36: section [1000] appears twice (first at line 17)"},
      {with(s, "PDOMapping=1", "PDOMapping=1\nnot a key value line"), "t.eds:47: 'not a key value line' is not a section header"},
      {with(s, "[1A00sub1]", "[2000]\nParameterName=x\n[1A00sub1]"), "t.eds:36: [2000]: object 0x2000 is not in any object list"},
      {with(s, "AccessType=const", "AccessType=const\nLowLimit=5\nHighLimit=1"), "t.eds:17: [1000] LowLimit exceeds HighLimit"},
      {with(s, "[DeviceInfo]", "[Device"), "t.eds:2: malformed section header '[Device'"},
  };
  for (const auto& c : cases) {
    const std::string m = err(c.text);
    EXPECT_NE(m.find(c.expect), std::string::npos) << "expected: " << c.expect << "\n     got: " << m;
  }
}

TEST(Eds, NumbersNodeIdCompactArraysAndDcf) {
  std::string s = with(kSmall, "DefaultValue=0x00020192", "DefaultValue=$NODEID+0x180");
  s = with(s, "[6041]", "[6041]\nParameterValue=0x1237");
  s = with(s, "; a test device", "[DeviceComissioning]\nNodeID=5\n[FileInfo]\nFileName=t.dcf");
  s = with(s, "SupportedObjects=1\n1=0x6041", "SupportedObjects=2\n1=0x6041\n2=0x1016");
  s += "\n[1016]\nParameterName=Consumer heartbeat\nObjectType=0x8\nDataType=0x0007\nAccessType=rw\nCompactSubObj=3\nDefaultValue=010\n";
  auto e = parse_eds(s, "t.dcf");
  ASSERT_TRUE(e) << e.error().message;
  EXPECT_TRUE(e->dcf);
  const EdsEntry* t = e->find(0x1000, 0);
  EXPECT_TRUE(t->default_plus_node_id);
  EXPECT_EQ(t->default_for(5), 0x185);
  EXPECT_EQ(e->find(0x6041, 0)->parameter_value, "0x1237");
  ASSERT_EQ(e->object(0x1016)->entries.size(), 4u);  // sub 0 + 3
  EXPECT_EQ(e->find(0x1016, 0)->default_value, 3);
  EXPECT_EQ(e->find(0x1016, 3)->default_value, 8) << "010 is octal";
  EXPECT_EQ(e->find(0x1016, 3)->access, EdsAccess::rw);
}

TEST(Eds, ShippedSimDriveEdsParses) {
  auto e = load_eds(source_dir() + "/deploy/canopen/rehab-simdrive.eds");
  ASSERT_TRUE(e) << e.error().message;
  EXPECT_EQ(e->source, "rehab-simdrive.eds");
  EXPECT_EQ(e->product_name, "RehabLink SimDrive 402");
  EXPECT_EQ(e->find(0x1018, 4)->default_for(3), 0x1003);
  EXPECT_EQ(e->find(0x1400, 1)->default_for(2), 0x202);
  EXPECT_EQ(e->find(0x1801, 1)->default_for(2), 0x80000282);
  EXPECT_EQ(e->object(0x1800)->entries.count(4), 0u) << "TPDO sub 4 is reserved";
  EXPECT_EQ(e->find(0x605A, 0)->high, 8);
  EXPECT_EQ(e->find(0x60C2, 2)->low, -6);
  // The built-in copy is the same file.
  EXPECT_EQ(embedded_eds("rehab-simdrive.eds"), shipped_text());
}

// The EDS describes the simulated drive: the same objects, types, access and
// mappability, and its defaults are the drive's values after power-on.
TEST(Eds, ShippedEdsMatchesTheSimulatedDrive) {
  auto e = load_eds(source_dir() + "/deploy/canopen/rehab-simdrive.eds");
  ASSERT_TRUE(e) << e.error().message;
  can::VirtualCanBus bus;
  const NodeId node = 2;
  SimDrive drive(bus.open("node"), SimDriveParams{.node = node});
  drive.power_on(1);
  std::set<std::uint32_t> in_od;
  drive.od().for_each([&](const OdEntry& o) {
    in_od.insert(static_cast<std::uint32_t>(o.index) << 8 | o.sub);
    const EdsEntry* x = e->find(o.index, o.sub);
    ASSERT_NE(x, nullptr) << std::hex << o.index << ":" << int(o.sub) << " missing in the EDS";
    const EdsAccess want = o.access == Access::ro ? EdsAccess::ro
                           : o.access == Access::wo ? EdsAccess::wo
                           : o.access == Access::rw ? EdsAccess::rw
                                                    : EdsAccess::const_;
    EXPECT_EQ(x->access, want) << std::hex << o.index << ":" << int(o.sub);
    EXPECT_EQ(x->pdo_mapping, o.mappable) << std::hex << o.index << ":" << int(o.sub);
    const unsigned bits = data_type_bits(x->data_type);
    if (o.variable_size) {
      EXPECT_EQ(bits, 0u) << std::hex << o.index;
    } else {
      EXPECT_EQ(bits / 8, o.value.size()) << std::hex << o.index << ":" << int(o.sub);
      std::int64_t v = 0;
      std::memcpy(&v, o.value.data(), o.value.size());
      if (data_type_name(x->data_type).rfind("INTEGER", 0) == 0 && o.value.size() < 8) {  // sign-extend
        const unsigned shift = 64 - 8 * static_cast<unsigned>(o.value.size());
        v = static_cast<std::int64_t>(static_cast<std::uint64_t>(v) << shift) >> shift;
      }
      ASSERT_TRUE(x->default_for(node)) << std::hex << o.index << ":" << int(o.sub);
      EXPECT_EQ(*x->default_for(node), v) << std::hex << o.index << ":" << int(o.sub);
    }
  });
  for (const auto& [index, obj] : e->objects) {
    for (const auto& [sub, x] : obj.entries) {
      EXPECT_TRUE(in_od.count(static_cast<std::uint32_t>(index) << 8 | sub))
          << std::hex << index << ":" << int(sub) << " is in the EDS but not in the drive";
    }
  }
}

TEST(Eds, ShippedBusFilesNameTheEds) {
  for (const char* robot : {"ulrr", "spindle"}) {
    auto file = load_bus_config(source_dir() + "/deploy/canopen/" + robot + ".toml");
    ASSERT_TRUE(file) << file.error().message;
    auto built_in = parse_bus_config(embedded_bus_config(robot), "built-in");
    ASSERT_TRUE(built_in) << built_in.error().message;
    for (const auto* c : {&*file, &*built_in}) {
      for (const auto& d : c->drives) {
        ASSERT_NE(d.eds, nullptr) << robot << " " << d.joint;
        EXPECT_EQ(d.eds->source, "rehab-simdrive.eds");
      }
    }
  }
  auto bad = parse_bus_config(with(std::string(embedded_bus_config("ulrr")), "eds = \"rehab-simdrive.eds\"", "eds = \"nope.eds\""),
                              "u.toml");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("u.toml: drive[1] 'drive_unit_1': eds 'nope.eds': not a built-in EDS"), std::string::npos)
      << bad.error().message;
}

namespace {
// The first ULRR drive, configured against a modified copy of the shipped EDS.
rehab::Status add_axis_with_eds(const std::string& eds_text) {
  auto bus = parse_bus_config(embedded_bus_config("ulrr"), "built-in");
  EXPECT_TRUE(bus);
  DriveConfig d = bus->drives[0];
  auto eds = parse_eds(eds_text, "x.eds");
  if (!eds) return tl::unexpected(eds.error());
  d.eds = std::make_shared<const Eds>(std::move(*eds));
  can::VirtualCanBus vbus;
  auto ch = vbus.open("master");
  Master master(*ch);
  Cia402Axis axis(master, d);
  return axis.add_to_master();
}
int line_of(const std::string& text, const std::string& what) {
  const auto p = text.find(what);
  return p == std::string::npos ? -1 : 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<long>(p), '\n'));
}
}  // namespace

TEST(Eds, NodeConfigurationIsCheckedBeforeItIsWritten) {
  const std::string eds = shipped_text();
  EXPECT_TRUE(add_axis_with_eds(eds));
  {  // read-only: the rated torque of this "drive" is fixed
    const std::string t = with(eds, "ParameterName=Motor rated torque (mNm)\nObjectType=0x7\nDataType=0x0007\nAccessType=rw",
                               "ParameterName=Motor rated torque (mNm)\nObjectType=0x7\nDataType=0x0007\nAccessType=ro");
    auto r = add_axis_with_eds(t);
    ASSERT_FALSE(r);
    const std::string want = "x.eds:" + std::to_string(line_of(t, "[6076]")) +
                             ": node 1: 0x6076:00 (rated torque) is read-only (AccessType=ro)";
    EXPECT_NE(r.error().message.find(want), std::string::npos) << r.error().message << "\nwant: " << want;
  }
  {  // an object the drive does not have: no following-error window
    std::string t = with(eds, "=0x6065\n", "=0x2001\n");
    t = with(t, "[6065]\n", "[2001]\n");
    auto r = add_axis_with_eds(t);
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message.find("x.eds: node 1: 0x6065:00 (following error window) is not in the node's dictionary"),
              std::string::npos)
        << r.error().message;
  }
  {  // a value outside the object's limits
    const std::string t = with(eds, "DefaultValue=6\nPDOMapping=0\nLowLimit=0\nHighLimit=8",
                               "DefaultValue=2\nPDOMapping=0\nLowLimit=0\nHighLimit=2");
    auto r = add_axis_with_eds(t);
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message.find("0x605A:00 (quick stop option) = 6 is outside the object's range 0..2"), std::string::npos)
        << r.error().message;
  }
  {  // a mapping of an object that may not be mapped
    const std::string t = with(eds, "ParameterName=Position actual value (counts)\nObjectType=0x7\nDataType=0x0004\nAccessType=ro\nDefaultValue=0\nPDOMapping=1",
                               "ParameterName=Position actual value (counts)\nObjectType=0x7\nDataType=0x0004\nAccessType=ro\nDefaultValue=0\nPDOMapping=0");
    auto r = add_axis_with_eds(t);
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message.find("maps 0x6064:00, which may not be mapped (PDOMapping=0)"), std::string::npos)
        << r.error().message;
  }
  {  // a mode the drive does not support
    const std::string t = with(eds, "DefaultValue=0x000002C1", "DefaultValue=0x00000001");
    auto r = add_axis_with_eds(t);
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message.find("do not include mode 7 (interpolated_position)"), std::string::npos) << r.error().message;
  }
}
