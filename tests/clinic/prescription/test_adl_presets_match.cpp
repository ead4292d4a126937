// The clinic's ADL presets (what it writes into prescriptions and checks the
// patient's range against) are the device's profiles: same axes, same main
// amplitude, same peak speed.
#include <gtest/gtest.h>

#include <cmath>

#include "clinic/prescription/capabilities.hpp"
#include "idl/contract/catalogue.hpp"
#include "device/control/adl_profiles.hpp"

TEST(AdlPresets, ClinicAndDeviceAgree) {
  using CT = rehab::prescription::AdlTask;
  using DT = rehab::control::AdlTask;
  const std::pair<CT, DT> tasks[] = {{CT::kJar, DT::kJar},   {CT::kLadle, DT::kLadle}, {CT::kPitcher, DT::kPitcher},
                                     {CT::kBook, DT::kBook}, {CT::kCup, DT::kCup},     {CT::kScrewdriver, DT::kScrewdriver}};
  for (const auto& [c, d] : tasks) {
    const auto cp = rehab::prescription::adl_preset(c);
    ASSERT_TRUE(cp);
    const auto dp = rehab::control::adl_preset(d);
    SCOPED_TRACE(rehab::control::to_string(d));
    EXPECT_NEAR(cp->amplitude_rad, dp.main_amplitude_rad(), 1e-12);
    EXPECT_NEAR(cp->speed_rad_s, dp.peak_speed_rad_s(), 1e-12);
    // A circular profile (the ladle's cone) moves both tilt axes with amplitude[0] as its radius.
    const bool circular = dp.shape == rehab::control::AdlShape::kCircular;
    for (std::size_t i = 0; i < 3; ++i)
      EXPECT_EQ(cp->axes[i], circular ? i < 2 : dp.amplitude_rad[i] != 0.0) << "axis " << i;
    // The object a block without M / B / K gets is the device's own, on every axis of the object.
    const auto o = rehab::contract::adl_object(c);
    for (std::size_t i = 0; i < 3; ++i) {
      if (!o.object_axis[i]) continue;
      EXPECT_EQ(cp->inertia_kgm2, o.inertia_kgm2[i]) << "axis " << i;
      EXPECT_EQ(cp->damping_Nms_rad, o.damping_Nms_rad[i]) << "axis " << i;
      EXPECT_EQ(cp->stiffness_Nm_rad, o.stiffness_Nm_rad[i]) << "axis " << i;
    }
  }
}
