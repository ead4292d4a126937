#pragma once
// The rest after a block that ends while the handle moves, on the ULRR
// (test_modes: the rest stays inside the ROM; test_realtime: it allocates
// nothing): a passive circle cut short by its duration while heading for
// its lowest point, the prescribed ROM's lower y edge 6 mm below that point.
#include <algorithm>
#include <cstddef>
#include <string>
#include <vector>

#include "tests/device/control/rig.hpp"

namespace rehab::testing {

struct CutShortCircle {
  control::BlockSpec block;       // the circle, cut to end at end_cycle, then a 2 s rest
  control::SafetyLimits limits;   // the ROM with its lower y edge at rom_y_lo_m
  double rom_y_lo_m = 0.0;
  std::size_t end_cycle = 0;      // cycles after START's first step at which the block ends
  bool ends_going_down = false;   // y still decreasing at end_cycle
  std::string message;            // empty when the uncut circle ran
};

// Runs the uncut circle once on patient p to find where it goes down, 10 mm
// above its lowest point (the cut run is the same cycle for cycle until then).
inline CutShortCircle cut_short_circle(const sim::SimParams& p) {
  CutShortCircle s;
  s.block.mode = control::Mode::kPassiveTrajectory;
  s.block.trajectory = control::TrajectoryKind::kCircle;
  s.block.path_speed_m_s = 0.1;
  s.block.repetitions = 1;
  std::vector<double> ys;
  {
    Rig r(hardware::DeviceModel::kUlrr, p);
    if (!r.ok) {
      s.message = r.message;
      return s;
    }
    r.run(0.3);
    const control::Plan* plan = r.plan({s.block});
    if (plan == nullptr) {
      s.message = r.message;
      return s;
    }
    r.prescribe(plan);
    r.command(control::CommandKind::kStartSession);
    r.step();
    while (r.ctl->in_session() && r.cycle < 40000) {
      r.step();
      ys.push_back(r.ctl->task_state().q[1]);
    }
  }
  if (ys.empty()) {
    s.message = "the uncut circle recorded no cycle";
    return s;
  }
  const auto i_min = static_cast<std::size_t>(std::min_element(ys.begin(), ys.end()) - ys.begin());
  std::size_t i_end = i_min;
  while (i_end > 0 && ys[i_end] < ys[i_min] + 0.010) --i_end;
  s.end_cycle = i_end;
  s.ends_going_down = i_end > 0 && ys[i_end - 1] > ys[i_end];
  s.rom_y_lo_m = ys[i_min] - 0.006;
  s.limits.rom = {control::AxisRange{-0.30, 0.30}, control::AxisRange{s.rom_y_lo_m, 0.60},
                  control::AxisRange{0.0, 0.30}};
  s.block.repetitions = 0;
  s.block.duration_s = static_cast<double>(i_end + 1) * 1e-3;
  s.block.rest_s = 2.0;
  return s;
}

}  // namespace rehab::testing
