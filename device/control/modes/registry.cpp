#include "device/control/modes/registry.hpp"

namespace rehab::control {

// The factories, one per mode file.
namespace modes {
std::unique_ptr<ExerciseMode> make_idle_mode(const ModeSetup& s);
std::unique_ptr<ExerciseMode> make_hold_mode(const ModeSetup& s);
std::unique_ptr<ExerciseMode> make_passive_mode(const ModeSetup& s);
std::unique_ptr<ExerciseMode> make_spring_mode(const ModeSetup& s);
std::unique_ptr<ExerciseMode> make_admittance_mode(const ModeSetup& s);
std::unique_ptr<ExerciseMode> make_assist_mode(const ModeSetup& s);
std::unique_ptr<ExerciseMode> make_rom_mode(const ModeSetup& s);
}  // namespace modes

namespace {

//                 id                    name               exercise needs_ref  factory
constexpr ModeTraits kModes[] = {
    {Mode::kIdle,           "idle",            false, false, &modes::make_idle_mode},
    {Mode::kHold,           "hold",            false, false, &modes::make_hold_mode},
    {Mode::kPassiveTrajectory,        "passive",         true,  true,  &modes::make_passive_mode},
    {Mode::kCooperativeSpring,         "spring",          true,  false, &modes::make_spring_mode},
    {Mode::kAdmittance,     "admittance",      true,  false, &modes::make_admittance_mode},
    {Mode::kAssistAsNeeded,         "assist",          true,  true,  &modes::make_assist_mode},
    {Mode::kRomAssessment,            "rom",             true,  false, &modes::make_rom_mode},
    {Mode::kProtectiveStop, "protective_stop", false, false, nullptr},
};

constexpr bool ids_fit() {
  for (const auto& t : kModes)
    if (static_cast<std::size_t>(t.id) >= ModeTable::kCapacity) return false;
  return true;
}
static_assert(ids_fit(), "a Mode value does not fit ModeTable::kCapacity");

}  // namespace

std::span<const ModeTraits> registered_modes() noexcept { return kModes; }

const ModeTraits* find_mode(Mode m) noexcept {
  for (const auto& t : kModes)
    if (t.id == m) return &t;
  return nullptr;
}

bool is_exercise(Mode m) noexcept {
  const ModeTraits* t = find_mode(m);
  return t != nullptr && t->exercise;
}

std::string_view to_string(Mode m) noexcept {
  const ModeTraits* t = find_mode(m);
  return t ? t->name : "idle";
}

std::unique_ptr<ExerciseMode> make_mode(Mode m, const ModeSetup& s) {
  const ModeTraits* t = find_mode(m);
  return t && t->make ? t->make(s) : nullptr;
}

ModeTable::ModeTable(const ModeSetup& s) {
  for (const auto& t : kModes)
    if (t.make) modes_[static_cast<std::size_t>(t.id)] = t.make(s);
}

}  // namespace rehab::control
