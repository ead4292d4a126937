#pragma once
// Builds and validates exercise plans against the device's capabilities
// (non-real-time: allocates; the result is handed to the RT controller).
//
// Validation (a rejection names the block and what is wrong, one line):
//  - the mode is registered (modes/registry.hpp) and selectable (not
//    protective_stop);
//  - a prescription block has repetitions > 0 or duration_s > 0;
//  - blocks of a mode that needs a reference (passive, assist) have one for
//    this device: SPINDLE an ADL task, the ULRR a section 4.1 trajectory;
//  - parameters are finite and in range (gains 0..1, speeds, amplitudes);
//  - the patient limits are consistent (lower < upper, non-negative);
//  - the reference of every such block, sampled at 100 Hz, is
//    reachable (inverse kinematics), stays inside device ROM ∩ patient ROM,
//    keeps the singularity margin at least twice the supervisor's limit,
//    and its joint speeds within the device's limits.
#include <memory>
#include <string>
#include <vector>

#include "device/control/control_config.hpp"
#include "device/control/task_space.hpp"
#include "device/control/types.hpp"

namespace rehab::control {

struct PlanRequest {
  std::vector<BlockSpec> blocks;
  SafetyLimits limits{};
  bool prescription = true;  // false: one SET_MODE block (no dose needed)
};

// `model` is a task model owned by the caller (not the RT one).
Result<std::unique_ptr<Plan>> build_plan(const PlanRequest& req, const ControlConfig& cfg, TaskModel& model,
                                         std::uint64_t id);

// The ULRR exercise of a block (scaled by path_size_m, timed at path_speed_m_s).
Result<kin::Trajectory> ulrr_block_path(const BlockSpec& b);

}  // namespace rehab::control
