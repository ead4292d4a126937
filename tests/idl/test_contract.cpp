// The contract's id bounds (idl/contract/ids.hpp) are the IDL's: the bounded
// strings of idl/common.idl as the IDL text of the types carries them. (The
// enumerations are checked at compile time: idl/contract_check.cpp.)
#include <gtest/gtest.h>

#include <string>

#include "idl/contract/ids.hpp"
#include "idl/idl_text.hpp"

using namespace rehab;

namespace {
bool declares(std::string_view idl, std::size_t bound, const char* name) {
  const std::string decl = "typedef string<" + std::to_string(bound) + "> " + name + ";";
  return idl.find(decl) != std::string_view::npos;
}
}  // namespace

TEST(IdlContract, IdBoundsAreTheIdlsBoundedStrings) {
  for (std::string_view idl : {idl_text::device(), idl_text::session(), idl_text::recording()}) {
    EXPECT_TRUE(declares(idl, contract::kDeviceIdMaxLength, "DeviceId"));
    EXPECT_TRUE(declares(idl, contract::kEntityIdMaxLength, "EntityId"));
    EXPECT_TRUE(declares(idl, contract::kReasonMaxLength, "Reason"));
  }
}

TEST(IdlContract, AnIdOfTheBoundsLengthIsAccepted) {
  EXPECT_TRUE(contract::id_length_ok(std::string(contract::kDeviceIdMaxLength, 'd'), contract::kDeviceIdMaxLength));
  EXPECT_FALSE(contract::id_length_ok(std::string(contract::kDeviceIdMaxLength + 1, 'd'), contract::kDeviceIdMaxLength));
  EXPECT_FALSE(contract::id_length_ok("", contract::kDeviceIdMaxLength));
}
