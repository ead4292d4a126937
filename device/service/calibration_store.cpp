// The device's calibration history file (CalibrationStore: one
// "version offset0 offset1 offset2" line per calibration, the last one
// applied) and the rule that refuses a new calibration (calibration_refusal).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "device/service/device_service.hpp"

namespace rehab::device {

Status CalibrationStore::load() {
  history_.clear();
  if (path_.empty()) return {};
  std::ifstream in(path_);
  if (!in) return {};  // none yet
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    Calibration c;
    if (!(ls >> c.version >> c.offsets[0] >> c.offsets[1] >> c.offsets[2]))
      return error(path_ + ":" + std::to_string(n) + ": expected 'version offset0 offset1 offset2'");
    history_.push_back(c);
  }
  return {};
}

Status CalibrationStore::save() const {
  if (path_.empty()) return {};
  const std::string tmp = path_ + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    if (!out) return error("cannot write " + tmp);
    out << "# version offset0 offset1 offset2 (rad, or m for the ULRR lift); last line applied\n";
    out.precision(17);
    for (const auto& c : history_) out << c.version << ' ' << c.offsets[0] << ' ' << c.offsets[1] << ' ' << c.offsets[2] << '\n';
    if (!out) return error("cannot write " + tmp);
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path_, ec);
  if (ec) return error("cannot replace " + path_ + ": " + ec.message());
  return {};
}

Status CalibrationStore::push(const Calibration& c) {
  history_.push_back(c);
  return save();
}

Result<Calibration> CalibrationStore::rollback() {
  if (history_.empty()) return error("no calibration to roll back");
  history_.pop_back();
  if (auto s = save(); !s) return tl::unexpected(s.error());
  return current();
}

Result<Calibration> CalibrationStore::previous() const {
  if (history_.empty()) return error("no calibration to roll back");
  return history_.size() >= 2 ? history_[history_.size() - 2] : Calibration{};
}

std::string calibration_refusal(hardware::DeviceModel model, const Calibration& current,
                                const hardware::Axes& offsets, const hardware::Axes& stddev,
                                const CalibrationLimits& limits) {
  auto fmt = [](double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.3f", v);
    return std::string(b);
  };
  for (std::size_t k = 0; k < 3; ++k) {
    const bool lift = model == hardware::DeviceModel::kUlrr && k == 2;
    const double scale = lift ? 1e3 : 180.0 / 3.14159265358979323846;  // to mm or deg
    const char* unit = lift ? " mm" : " deg";
    const std::string name = std::string(lift ? "lift offset" : "offset ") + (lift ? "" : std::to_string(k + 1));
    if (!std::isfinite(offsets[k]) || !std::isfinite(stddev[k]))
      return name + " or its standard deviation is not a finite number";
    const double change = std::abs(offsets[k] - current.offsets[k]);
    const double max_change = lift ? limits.max_change_m : limits.max_change_rad;
    if (max_change > 0.0 && change > max_change)
      return name + " would change by " + fmt(change * scale) + unit + " (from " + fmt(current.offsets[k] * scale) +
             " to " + fmt(offsets[k] * scale) + "), more than the " + fmt(max_change * scale) + unit +
             " the device accepts";
    const double max_sd = lift ? limits.max_stddev_m : limits.max_stddev_rad;
    if (max_sd > 0.0 && stddev[k] > max_sd)
      return name + " has a standard deviation of " + fmt(stddev[k] * scale) + unit + ", more than the " +
             fmt(max_sd * scale) + unit + " the device accepts";
  }
  return {};
}
}  // namespace rehab::device
