// rehab-calibrate: encoder offsets from motion capture (docs/calibration.md).
//   rehab-calibrate fit --model spindle|ulrr --input FILE [--markers [--encoders FILE]] [--json]
//   rehab-calibrate simulate --model spindle|ulrr --offsets A,B,C --noise-deg N
//                   --outliers P --seed S [--samples N] [--output FILE]
//                   [--markers [--dropout P] [--encoders-output FILE]]
//   rehab-calibrate serve [--device-id ID] [--dds-domain N] [--dds-profile P]        (DDS service)
//   rehab-calibrate mocap-sim --device-id ID --offsets A,B,C --noise-deg N  (simulated motion capture)
// Errors: one line on stderr, exit status 1; 3 a fit that did not succeed; 64 for usage
// errors, 70 for an internal error (device/cli/options.hpp).
#include <atomic>
#include <cmath>
#include <csignal>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "device/calibration/calibration.hpp"
#include "device/calibration/markers.hpp"
#include "device/calibration/recording.hpp"
#include "device/calibration/simulate.hpp"
#include "device/core/units.hpp"
#include "clinic/calibration/service.hpp"
#include "device/cli/options.hpp"
#include "device/core/log.hpp"
#include "device/core/main_guard.hpp"
#include "device/core/version.hpp"

namespace {

using namespace rehab;
using namespace rehab::calib;

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop.store(true); }

int die(const std::string& msg) {
  log::error("%s", msg.c_str());
  return cli::kFailed;
}

nlohmann::json num(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

nlohmann::json to_json(const CalibrationSummary& s) {
  const bool sp = s.device == DeviceKind::kSpindle;
  const double deg = 180.0 / kPi;
  nlohmann::json j;
  j["device"] = std::string(device_name(s.device));
  j["status"] = std::string(outcome_name(s.outcome));
  j["message"] = s.message;
  const int n_deg = sp ? 3 : 2;
  for (int i = 0; i < n_deg; ++i) {
    j["offsets_deg"].push_back(num(s.offsets_si[i] * deg));
    j["offsets_stddev_deg"].push_back(num(s.offsets_stddev_si[i] * deg));
    j["rms_before_deg"].push_back(num(s.rms_before_si[i] * deg));
    j["rms_after_deg"].push_back(num(s.rms_after_si[i] * deg));
  }
  if (!sp) {
    j["offsets_mm"] = {num(s.offsets_si[2] * 1e3)};
    j["offsets_stddev_mm"] = {num(s.offsets_stddev_si[2] * 1e3)};
    j["rms_before_mm"] = {num(s.rms_before_si[2] * 1e3)};
    j["rms_after_mm"] = {num(s.rms_after_si[2] * 1e3)};
  }
  for (int i = 0; i < 3; ++i) {
    j["offsets_si"].push_back(num(s.offsets_si[i]));
    j["offsets_stddev_si"].push_back(num(s.offsets_stddev_si[i]));
  }
  j["frame_rotation_wxyz"] = {s.frame_rotation.w(), s.frame_rotation.x(), s.frame_rotation.y(), s.frame_rotation.z()};
  j["frame_translation_m"] = {s.frame_translation_m[0], s.frame_translation_m[1], s.frame_translation_m[2]};
  j["time_offset_s"] = s.time_offset_s;
  for (const FittedParameter& p : s.parameters) {
    const char* state = p.state == ParameterState::kFitted ? "fitted" : p.state == ParameterState::kHeld ? "held" : "refused";
    j["parameters"].push_back({{"name", p.name}, {"unit", p.unit}, {"value", num(p.value_si * p.display_scale)},
                               {"stddev", num(p.stddev_si * p.display_scale)}, {"state", state}, {"reason", p.reason}});
  }
  const double ru = sp ? deg : 1e3;
  const auto& a = s.residuals_after;
  const auto& b = s.residuals_before;
  j["residual_unit"] = sp ? "deg" : "mm";
  j["residuals_before"] = {{"p50", b.p50 * ru}, {"p90", b.p90 * ru}, {"p95", b.p95 * ru}, {"p99", b.p99 * ru}, {"max", b.max * ru}};
  j["residuals_after"] = {{"p50", a.p50 * ru}, {"p90", a.p90 * ru}, {"p95", a.p95 * ru}, {"p99", a.p99 * ru}, {"max", a.max * ru}};
  j["noise_stddev"] = s.noise_stddev_si * ru;
  j["samples"] = s.samples;
  j["outliers"] = s.outliers;
  j["iterations"] = s.iterations;
  j["termination"] = s.termination;
  j["solve_time_ms"] = s.total_time_s * 1e3;
  return j;
}

Result<std::vector<double>> parse_list(const std::string& text, std::size_t n, const std::string& what = "--offsets") {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      std::size_t used = 0;
      const double x = std::stod(item, &used);
      if (used != item.size() || !std::isfinite(x)) throw std::invalid_argument(item);
      v.push_back(x);
    } catch (const std::exception&) {
      return error(what + ": '" + item + "' is not a number");
    }
  }
  if (v.size() != n) return error(what + " needs " + std::to_string(n) + " comma-separated values");
  return v;
}

}  // namespace

static int run_main(int argc, char** argv) {
  CLI::App app{"rehab-calibrate: home-posture encoder offsets from motion capture"};
  app.set_version_flag("--version", rehab::version::line("rehab-calibrate"));
  cli::Style style(app, "rehab-calibrate", log::Style::kService,
                   "  1   the input cannot be used, or the DDS service failed\n"
                   "  3   fit: the fit did not succeed (see its status)\n");
  app.require_subcommand(1);

  std::string device = "spindle", input, output, offsets = "0,0,0";
  std::string encoders, frame_deg = "0,0,0", dds_profile = "rehab_local", device_id;
  bool json = false, markers = false, markers_only = false, quiet = false;
  double noise_deg = -1.0, noise_mm = -1.0, outliers = 0.0, dropout = 0.0, duration_s = 0.0;
  int max_requests = 0, every = 1, dds_domain = 0;
  std::uint64_t seed = 1;
  std::size_t samples = 3000;

  auto* fit = app.add_subcommand("fit", "fit the offsets to a pose-level CSV recording");
  style.model(*fit, device, true, {"--device"});
  fit->add_option("--input", input, "pose-level CSV (docs/calibration.md)")->required();
  style.json(*fit, json, "print the result as JSON");
  fit->add_flag("--markers", markers, "--input is a marker-level CSV (frame,t_s,marker,x_mm,y_mm,z_mm)");
  fit->add_option("--encoders", encoders, "with --markers: encoder CSV (default: <input>.encoders.csv)");

  auto* sim = app.add_subcommand("simulate", "write a synthetic recording from the kinematic model");
  style.model(*sim, device, true, {"--device"});
  sim->add_option("--offsets", offsets, "true offsets A,B,C (deg; ULRR lift in mm)");
  sim->add_option("--noise-deg", noise_deg, "SPINDLE pose noise per axis [deg]");
  sim->add_option("--noise-mm", noise_mm, "ULRR position noise per coordinate [mm]");
  sim->add_option("--outliers", outliers, "fraction of gross outliers (0..0.5)");
  sim->add_option("--seed", seed, "random seed");
  sim->add_option("--samples", samples, "motion-capture epochs (100 Hz; encoders at 500 Hz)");
  sim->add_option("--output", output, "output CSV (default: standard output)");
  sim->add_flag("--markers", markers, "write a marker-level CSV (needs --output) and an encoder CSV");
  sim->add_option("--dropout", dropout, "with --markers: probability a marker is occluded in a frame");
  sim->add_option("--encoders-output", encoders, "with --markers: encoder CSV (default: <output>.encoders.csv)");

  auto* srv = app.add_subcommand("serve", "DDS calibration service (CalibrationRequest -> CalibrationResult)");
  style.device_id(*srv, device_id, "serve only this device (default: every device)", false);
  auto* srv_domain = style.dds_domain(*srv, dds_domain);
  style.dds_profile(*srv, dds_profile);
  srv->add_option("--max-requests", max_requests, "exit after this many results (0: run until stopped)");
  srv->add_option("--dump-dir", output, "also write each capture as a pose-level CSV into this directory");
  srv->add_flag("--quiet", quiet, "no log on stderr");

  auto* mcs = app.add_subcommand("mocap-sim", "simulated motion capture of one device (publishes MocapSample)");
  style.device_id(*mcs, device_id, "device to observe", true);
  mcs->add_option("--offsets", offsets, "true home-posture offsets A,B,C (deg; ULRR lift in mm)");
  mcs->add_option("--noise-deg", noise_deg, "SPINDLE rotation noise per axis [deg]");
  mcs->add_option("--noise-mm", noise_mm, "ULRR position noise per coordinate [mm]");
  mcs->add_option("--frame-deg", frame_deg, "SPINDLE: motion-capture frame rotation, angle-axis vector [deg]");
  mcs->add_option("--dropout", dropout, "probability a marker is occluded in a frame");
  mcs->add_flag("--markers-only", markers_only, "publish markers only (the service computes the pose)");
  mcs->add_option("--every", every, "publish every n-th device state (100 Hz state: 1 = 100 Hz)");
  mcs->add_option("--seed", seed, "random seed");
  mcs->add_option("--duration-s", duration_s, "stop after this time (0: until stopped)");
  auto* mcs_domain = style.dds_domain(*mcs, dds_domain);
  style.dds_profile(*mcs, dds_profile);
  mcs->add_flag("--quiet", quiet, "no log on stderr");

  if (auto rc = style.parse(argc, argv)) return *rc;

  if (srv->parsed() || mcs->parsed()) {
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
  }
  if (srv->parsed()) {
    rehab::calibsvc::ServeOptions so;
    if (srv_domain->count() > 0) so.dds_domain = dds_domain;
    so.dds_profile = dds_profile;
    so.device_id = device_id;
    so.max_requests = max_requests;
    so.dump_dir = output;
    so.quiet = quiet;
    return rehab::calibsvc::serve(so, g_stop);
  }
  if (mcs->parsed()) {
    rehab::calibsvc::MocapSimOptions mo;
    if (mcs_domain->count() > 0) mo.dds_domain = dds_domain;
    mo.dds_profile = dds_profile;
    mo.device_id = device_id;
    auto off = parse_list(offsets, 3);
    if (!off) return die(off.error().message);
    auto fr = parse_list(frame_deg, 3, "--frame-deg");
    if (!fr) return die(fr.error().message);
    // The device kind is learnt from DeviceInfo: mocap_sim converts (deg, deg, deg|mm) then.
    mo.offsets_user = Eigen::Vector3d((*off)[0], (*off)[1], (*off)[2]);
    mo.frame_rotvec_rad = Eigen::Vector3d(deg_to_rad((*fr)[0]), deg_to_rad((*fr)[1]), deg_to_rad((*fr)[2]));
    if (noise_deg >= 0.0 && noise_mm >= 0.0) return die("give --noise-deg (SPINDLE) or --noise-mm (ULRR), not both");
    mo.noise_deg = std::max(0.0, noise_deg);
    mo.noise_mm = std::max(0.0, noise_mm);
    if (!(dropout >= 0.0 && dropout <= 1.0)) return die("--dropout must lie in [0, 1]");
    mo.dropout = dropout;
    mo.markers_only = markers_only;
    if (every < 1) return die("--every must be >= 1");
    mo.every = every;
    mo.seed = seed;
    mo.duration_s = duration_s;
    mo.quiet = quiet;
    return rehab::calibsvc::mocap_sim(mo, g_stop);
  }

  auto dev = parse_device(device);
  if (!dev) return die(dev.error().message);

  if (fit->parsed()) {
    MarkerStats ms;
    if (!markers && !encoders.empty()) return die("--encoders needs --markers");
    auto rec = markers ? read_marker_recording(input, encoders.empty() ? default_encoder_path(input) : encoders, *dev, &ms)
                       : read_pose_csv_file(input, *dev);
    if (!rec) return die(rec.error().message);
    auto s = calibrate(*rec);
    if (!s) return die(s.error().message);
    if (json) {
      nlohmann::json j = to_json(*s);
      if (markers)
        j["marker_frames"] = {{"frames", ms.frames}, {"skipped", ms.skipped}, {"missing_markers", ms.missing_markers},
                              {"first_skipped_line", ms.first_skipped_line}};
      std::cout << j.dump(2) << "\n";
    } else {
      if (markers)
        std::cout << "marker frames: " << ms.frames << " read, " << ms.skipped << " skipped for missing markers"
                  << (ms.skipped ? " (first at line " + std::to_string(ms.first_skipped_line) + ")" : std::string())
                  << ", " << ms.missing_markers << " needed markers missing\n";
      std::cout << s->FullReport();
    }
    return s->outcome == CalibrationOutcome::kSucceeded ? 0 : 3;
  }

  SimulationOptions so;
  so.device = *dev;
  auto off = parse_list(offsets, 3);
  if (!off) return die(off.error().message);
  const bool sp = *dev == DeviceKind::kSpindle;
  so.offsets_si = Eigen::Vector3d(deg_to_rad((*off)[0]), deg_to_rad((*off)[1]),
                                  sp ? deg_to_rad((*off)[2]) : mm_to_m((*off)[2]));
  if (sp && noise_mm >= 0.0) return die("--noise-mm is for the ULRR; use --noise-deg for SPINDLE");
  if (!sp && noise_deg >= 0.0) return die("--noise-deg is for SPINDLE; use --noise-mm for the ULRR");
  so.noise_si = sp ? deg_to_rad(std::max(0.0, noise_deg)) : mm_to_m(std::max(0.0, noise_mm));
  so.outlier_fraction = outliers;
  so.seed = seed;
  so.samples = samples;
  auto rec = simulate(so);
  if (!rec) return die(rec.error().message);
  if (markers) {
    if (output.empty()) return die("--markers needs --output FILE (it writes two files)");
    if (auto ok = write_marker_files(output, encoders.empty() ? default_encoder_path(output) : encoders, *rec, dropout,
                                     seed);
        !ok)
      return die(ok.error().message);
    return 0;
  }
  if (!encoders.empty() || dropout != 0.0) return die("--encoders-output and --dropout need --markers");
  if (output.empty()) {
    write_pose_csv(std::cout, *rec);
    return 0;
  }
  if (auto ok = write_pose_csv_file(output, *rec); !ok) return die(ok.error().message);
  return 0;
}

int main(int argc, char** argv) {
  return rehab::guarded_main("rehab-calibrate", [&] { return run_main(argc, argv); });
}
