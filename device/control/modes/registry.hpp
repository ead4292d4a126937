#pragma once
// The registry of exercise modes: what each Mode is (its traits) and the
// factory of its ExerciseMode object. A mode is added by writing its file
// (modes/<name>.cpp, which defines make_<name>_mode()), one row in
// registry.cpp, its source in device/control/CMakeLists.txt and its tests;
// the Mode value itself mirrors msg::ExerciseMode (types.hpp, idl/).
//
// Threads: the traits are immutable (any thread). Building modes is set-up
// (allocates); ModeTable::get() is RT-safe.
#include <array>
#include <cstddef>
#include <memory>
#include <span>
#include <string_view>

#include "device/control/modes/exercise_mode.hpp"

namespace rehab::control {

struct ModeTraits {
  Mode id = Mode::kIdle;
  std::string_view name;         // stable lower-case name (logs, plan errors)
  bool exercise = false;         // a patient exercise: the supervisor's exercise checks apply,
                                 // calibration changes are refused
  bool needs_reference = false;  // a block needs a reference (SPINDLE ADL task, ULRR trajectory)
  // Null: not selectable; the state exists (protective stop: the output
  // stage's stop generator).
  std::unique_ptr<ExerciseMode> (*make)(const ModeSetup&) = nullptr;
};

// Every Mode this build knows, selectable or not.
std::span<const ModeTraits> registered_modes() noexcept;
// The traits of m; null when m is not a mode of this build.
const ModeTraits* find_mode(Mode m) noexcept;
bool is_exercise(Mode m) noexcept;
// Set-up: a new instance of m; null when m is not selectable.
std::unique_ptr<ExerciseMode> make_mode(Mode m, const ModeSetup& s);

// One instance of every selectable mode, indexed by Mode (built at set-up,
// so that switching modes in the loop allocates nothing).
class ModeTable {
 public:
  static constexpr std::size_t kCapacity = 16;  // Mode values are below this
  explicit ModeTable(const ModeSetup& s);
  ExerciseMode* get(Mode m) const noexcept {
    const auto i = static_cast<std::size_t>(m);
    return i < kCapacity ? modes_[i].get() : nullptr;
  }

 private:
  std::array<std::unique_ptr<ExerciseMode>, kCapacity> modes_{};
};

}  // namespace rehab::control
