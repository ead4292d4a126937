#include "clinic/calibration/service.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <limits>
#include <map>
#include <random>
#include <thread>
#include <vector>

#include <Eigen/Geometry>

#include "device/calibration/calibration.hpp"
#include "device/calibration/markers.hpp"
#include "device/calibration/recording.hpp"
#include "device/core/clock.hpp"
#include "device/core/log.hpp"
#include "device/core/units.hpp"
#include "device/kinematics/spindle.hpp"
#include "device/kinematics/ulrr.hpp"
#include "rehab/msg/calibrationPubSubTypes.h"
#include "rehab/msg/calibration_progressPubSubTypes.h"
#include "rehab/msg/devicePubSubTypes.h"
#include "device/dds/dds.hpp"

namespace rehab::calibsvc {

namespace msg = rehab::msg;
using namespace std::chrono_literals;

namespace {

void say(bool quiet, const char* who, const std::string& s) {
  if (!quiet) log::info("%s: %s", who, s.c_str());
}

msg::Stamp now_stamp() {
  msg::Stamp s;
  s.utc_ns(utc_ns());
  s.mono_ns(mono_ns());
  return s;
}

struct InfoSnapshot {
  msg::DeviceModel model = msg::DEVICE_MODEL_UNKNOWN;
  std::uint32_t version = 0;
  Eigen::Vector3d offsets = Eigen::Vector3d::Zero();
};

// The excitation of a device: SPINDLE has no single passive profile moving
// all three task axes, so the capture runs two ADL blocks one after the
// other: the ladle's cone (both tilts, 25 deg) and the screwdriver's turns
// about Z' (+-60 deg). The ULRR runs the passive circle (x and y); the lift
// offset needs no lift motion (it is a constant height difference).
msg::ExerciseBlock excitation_block(msg::DeviceModel model, int phase, double duration_s) {
  msg::ExerciseBlock b;
  b.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
  b.duration_s(duration_s);
  if (model == msg::DEVICE_MODEL_SPINDLE) {
    b.trajectory(msg::TRAJECTORY_ADL_PROFILE);
    if (phase == 0) {
      b.adl_task(msg::ADL_LADLE);
      b.rotation_amplitude_rad(deg_to_rad(25.0));
    } else {
      b.adl_task(msg::ADL_SCREWDRIVER);
    }
  } else {
    b.trajectory(msg::TRAJECTORY_CIRCLE);
  }
  return b;
}

class Server {
 public:
  Server(const ServeOptions& o, const std::atomic<bool>& stop) : opt_(o), stop_(stop) {}

  int run() {
    auto po = dds::options_from_environment({});
    if (!po) return fail(po.error().message);
    if (opt_.dds_domain >= 0) po->domain_id = opt_.dds_domain;
    po->profile = opt_.dds_profile;
    po->name = "rehab-calibrate/serve";
    auto p = dds::Participant::create(*po);
    if (!p) return fail(p.error().message);
    part_ = std::move(*p);
    // Permissions model (docs/deployment.md section 2, role calibrate), in
    // every profile: it reads every device's requests and info through
    // "device/*" (one device when --device-id is given), a capture's
    // streams through that device's partition (handle()), and writes
    // results and commands through one writer per device (device_writers),
    // so nothing addressed to one device reaches another.
    const dds::EndpointOptions where{
        .partitions = {opt_.device_id.empty() ? std::string(dds::partition::kAllDevices)
                                              : dds::partition::device(opt_.device_id)}};
    if (!opt_.device_id.empty())
      if (auto ok = dds::partition::check_device_id(opt_.device_id); !ok) return fail("--device-id: " + ok.error().message);
    auto rq = part_->reader<msg::CalibrationRequestPubSubType>(dds::topic::kCalibrationRequest, "calibration_request",
                                                               where);
    auto in = part_->reader<msg::DeviceInfoPubSubType>(dds::topic::kDeviceInfo, "device_info", where);
    for (const Error* e : {rq ? nullptr : &rq.error(), in ? nullptr : &in.error()})
      if (e) return fail(e->message);
    r_req_ = std::move(*rq);
    r_info_ = std::move(*in);
    say(opt_.quiet, "serve", "waiting for calibration requests" +
                                 (opt_.device_id.empty() ? std::string() : " for " + opt_.device_id));
    int done = 0;
    while (!stop_.load()) {
      r_req_->wait(50ms);
      take_info();
      take_requests();
      while (!queue_.empty() && !stop_.load()) {
        const msg::CalibrationRequest q = queue_.front();
        queue_.pop_front();
        handle(q);
        ++done;
        if (opt_.max_requests > 0 && done >= opt_.max_requests) {
          std::this_thread::sleep_for(500ms);  // let the reliable result reach its readers
          return 0;
        }
      }
    }
    return 0;
  }

 private:
  int fail(const std::string& m) {
    log::error("serve: %s", m.c_str());
    return 1;
  }

  bool ours(const std::string& dev) const { return opt_.device_id.empty() || dev == opt_.device_id; }

  // The result and command writers of one device's partition, made on first
  // use on this thread; null (said) when DDS refuses them.
  struct DeviceWriters {
    std::unique_ptr<dds::Writer<msg::CalibrationResultPubSubType>> result;
    std::unique_ptr<dds::Writer<msg::ExerciseCommandPubSubType>> command;
    std::unique_ptr<dds::Writer<msg::CalibrationProgressPubSubType>> progress;
  };
  DeviceWriters* device_writers(const std::string& dev, bool wait_for_readers = true) {
    if (auto it = writers_.find(dev); it != writers_.end()) {
      if (wait_for_readers) wait_matched(it->second);
      return &it->second;
    }
    if (auto ok = dds::partition::check_device_id(dev); !ok) {
      say(opt_.quiet, "serve", ok.error().message);
      return nullptr;
    }
    const dds::EndpointOptions own{.partitions = {dds::partition::device(dev)}};
    auto res = part_->writer<msg::CalibrationResultPubSubType>(dds::topic::kCalibrationResult, "calibration_result", own);
    auto cmd = part_->writer<msg::ExerciseCommandPubSubType>(dds::topic::kCommand, "command", own);
    auto prg = part_->writer<msg::CalibrationProgressPubSubType>(dds::topic::kCalibrationProgress,
                                                                 "calibration_progress", own);
    if (!res || !cmd || !prg) {
      say(opt_.quiet, "serve",
          "writers for " + dev + ": " + (!res ? res.error() : !cmd ? cmd.error() : prg.error()).message);
      return nullptr;
    }
    DeviceWriters* w =
        &writers_.emplace(dev, DeviceWriters{std::move(*res), std::move(*cmd), std::move(*prg)}).first->second;
    if (wait_for_readers) wait_matched(*w);
    return w;
  }
  // A new writer needs its readers matched before the first sample, or a
  // volatile command is lost (the device's reader is already there). Made
  // when the device's DeviceInfo arrives, they have normally matched long
  // before a request (over secure WAN a match takes about a second).
  static void wait_matched(DeviceWriters& w) {
    (void)w.command->wait_matched(1, 2s);
    (void)w.result->wait_matched(1, 2s);
  }

  // Samples whose key is not their writer's device partition are dropped
  // by take_from_devices; say how many, when it changes.
  template <class R>
  void report_foreign(const char* topic, const R& reader, std::uint64_t& seen) {
    if (reader->dropped_foreign() == seen) return;
    say(opt_.quiet, "serve",
        "dropped " + std::to_string(reader->dropped_foreign() - seen) + " " + topic +
            " sample(s) whose device id is not their writer's partition");
    seen = reader->dropped_foreign();
  }
  template <class M>
  static std::string key(const M& m) {
    return m.device_id().to_string();
  }

  void take_info() {
    r_info_->take_from_devices(key<msg::DeviceInfo>, [&](const msg::DeviceInfo& i, const auto&, const std::string&) {
      InfoSnapshot s;
      s.model = i.model();
      s.version = i.calibration_version();
      for (int k = 0; k < 3; ++k) s.offsets[k] = i.calibration_offsets_si()[static_cast<std::size_t>(k)];
      info_[i.device_id().to_string()] = s;
      // Writers made when the device appears have matched its readers
      // by the time a request for it comes.
      (void)device_writers(i.device_id().to_string(), false);
    });
  }
  void take_requests() {
    r_req_->take_from_devices(key<msg::CalibrationRequest>,
                              [&](const msg::CalibrationRequest& q, const auto&, const std::string& dev) {
                                if (!ours(dev)) return;
                                queue_.push_back(q);
                                progress(q, msg::CALIBRATION_PHASE_QUEUED);
                              });
    report_foreign("calibration_request", r_req_, foreign_requests_);
    report_foreign("device_info", r_info_, foreign_infos_);
  }
  void command(const std::string& dev, const msg::ExerciseBlock& b) {
    msg::ExerciseCommand c;
    c.device_id(dev);
    c.command_sequence(static_cast<unsigned long long>(utc_ns()));
    c.timestamp(now_stamp());
    c.kind(msg::COMMAND_SET_MODE);
    c.issuer("rehab-calibrate");
    c.block(b);
    DeviceWriters* w = device_writers(dev);
    if (w == nullptr || !w->command->write(c)) say(opt_.quiet, "serve", "command to " + dev + " not written");
  }

  // The request's progress (idl/calibration_progress.idl), written on this
  // thread: on each phase change and, while capturing, every 250 ms. Best
  // effort: a progress sample that cannot be written is not worth failing
  // the calibration for (the result says how it ended).
  void progress(const msg::CalibrationRequest& q, msg::CalibrationPhase phase, double captured_s = 0.0,
                double needed_s = 0.0, bool excitation = false, std::size_t states = 0, std::size_t mocap = 0) {
    DeviceWriters* w = device_writers(q.device_id().to_string(), false);
    if (w == nullptr) return;
    msg::CalibrationProgress m;
    m.device_id(q.device_id());
    m.request_id(q.request_id());
    m.timestamp(now_stamp());
    m.phase(phase);
    m.seconds_captured(captured_s);
    m.seconds_needed(needed_s);
    m.excitation_running(excitation);
    m.device_samples(static_cast<std::uint32_t>(std::min<std::size_t>(states, std::numeric_limits<std::uint32_t>::max())));
    m.mocap_samples(static_cast<std::uint32_t>(std::min<std::size_t>(mocap, std::numeric_limits<std::uint32_t>::max())));
    (void)w->progress->write(m);
  }

  void publish(const msg::CalibrationRequest& q, msg::CalibrationResult r) {
    const std::string dev = q.device_id().to_string();
    r.device_id(dev);
    r.request_id(q.request_id());
    r.timestamp(now_stamp());
    const std::uint32_t base = std::max(info_.count(dev) ? info_[dev].version : 0u, last_version_[dev]);
    r.calibration_version(base + 1);
    last_version_[dev] = base + 1;
    DeviceWriters* w = device_writers(dev);
    if (w == nullptr || !w->result->write(r)) say(opt_.quiet, "serve", "result for " + dev + " not written");
    progress(q, msg::CALIBRATION_PHASE_DONE);
    say(opt_.quiet, "serve",
        dev + ": result version " + std::to_string(r.calibration_version()) + " status " +
            std::to_string(static_cast<int>(r.status())) + ": " + r.message().to_string());
  }

  void publish_failure(const msg::CalibrationRequest& q, const std::string& why) {
    msg::CalibrationResult r;
    r.status(msg::CALIBRATION_FAILED);
    r.message(why.substr(0, 255));
    publish(q, r);
  }

  static constexpr std::chrono::seconds kCaptureMatch{10};
  template <class R>
  bool wait_capture_matched(const R& reader) const {
    const auto deadline = std::chrono::steady_clock::now() + kCaptureMatch;
    while (!stop_.load() && std::chrono::steady_clock::now() < deadline)
      if (reader.wait_matched(1, 100ms)) return true;
    return false;
  }

  void handle(const msg::CalibrationRequest& q) {
    const std::string dev = q.device_id().to_string();
    say(opt_.quiet, "serve", "request " + q.request_id().to_string() + " for " + dev + " from " +
                                 q.requested_by().to_string());
    progress(q, msg::CALIBRATION_PHASE_PREPARING);
    // DeviceInfo is transient-local: it normally arrived long ago; wait briefly otherwise.
    const auto info_deadline = std::chrono::steady_clock::now() + 3s;
    while (!info_.count(dev) && std::chrono::steady_clock::now() < info_deadline && !stop_.load()) {
      r_info_->wait(50ms);
      take_info();
    }
    if (!info_.count(dev)) return publish_failure(q, "no DeviceInfo from device " + dev + " (is it running?)");
    const InfoSnapshot info = info_[dev];
    msg::DeviceModel model = q.model() != msg::DEVICE_MODEL_UNKNOWN ? q.model() : info.model;
    if (model != info.model && info.model != msg::DEVICE_MODEL_UNKNOWN)
      return publish_failure(q, "request names a different model than the device reports");
    if (model != msg::DEVICE_MODEL_SPINDLE && model != msg::DEVICE_MODEL_ULRR)
      return publish_failure(q, "unknown device model");
    double T = q.capture_duration_s() > 0.0 ? q.capture_duration_s() : opt_.default_duration_s;
    if (!(std::isfinite(T) && T >= 1.0 && T <= opt_.max_duration_s))
      return publish_failure(q, "capture_duration_s must lie in [1, " + std::to_string(opt_.max_duration_s) + "] s");

    // The capture's streams: this device's only, read only while it lasts.
    // A reader of every device's state kept between requests made every
    // home send its 100 Hz DeviceState to this service all day, to be
    // dropped here (50 homes: 5,000 samples a second over the WAN, each
    // encrypted, and a quarter of a core in this process).
    const dds::EndpointOptions own{.partitions = {dds::partition::device(dev)}};
    auto state = part_->reader<msg::DeviceStatePubSubType>(dds::topic::kDeviceState, "device_state", own);
    auto mocap = part_->reader<msg::MocapSamplePubSubType>(dds::topic::kMocap, "mocap", own);
    if (!state || !mocap)
      return publish_failure(q, "capture readers for " + dev + ": " + (!state ? state.error() : mocap.error()).message);
    // Matched before the capture's clock starts (a secure match over a WAN
    // takes about a second). A missing motion-capture source is not waited
    // for beyond that: the fit then says it had too few samples.
    if (!wait_capture_matched(**state))
      return publish_failure(q, "device " + dev + " publishes no DeviceState (no match in " +
                                    std::to_string(kCaptureMatch.count()) + " s)");
    (void)wait_capture_matched(**mocap);

    calib::Recording rec;
    rec.device = model == msg::DEVICE_MODEL_SPINDLE ? calib::DeviceKind::kSpindle : calib::DeviceKind::kUlrr;
    const std::int64_t t0 = utc_ns();
    auto rel = [t0](const msg::Stamp& s) { return static_cast<double>(s.utc_ns() - t0) * 1e-9; };
    std::size_t mocap_skipped = 0;
    const auto start = std::chrono::steady_clock::now();
    const auto dur = std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(T));
    int phase = -1;
    // Drop what arrived while matching, before the capture started.
    (*state)->take([](const msg::DeviceState&, const auto&) {});
    (*mocap)->take([](const msg::MocapSample&, const auto&) {});
    auto next_progress = start;
    while (!stop_.load()) {
      const auto now = std::chrono::steady_clock::now();
      if (now - start >= dur) break;
      if (q.run_excitation()) {
        const int want = rec.device == calib::DeviceKind::kSpindle && now - start >= dur / 2 ? 1 : 0;
        if (want != phase) {
          phase = want;
          command(dev, excitation_block(model, phase, T));
        }
      }
      if (now >= next_progress) {
        progress(q, msg::CALIBRATION_PHASE_CAPTURING, std::chrono::duration<double>(now - start).count(), T,
                 q.run_excitation(), rec.encoders.size(), rec.mocap.size());
        next_progress = now + 250ms;
      }
      (*state)->wait(20ms);
      take_info();
      take_requests();
      (*state)->take_from_devices(key<msg::DeviceState>, [&](const msg::DeviceState& s, const auto&, const std::string& from) {
        if (from != dev) return;
        const double t = rel(s.timestamp());
        if (!rec.encoders.empty() && !(t > rec.encoders.back().t_s)) return;
        Eigen::Vector3d raw;
        for (int k = 0; k < 3; ++k)
          raw[k] = s.joint_position_si()[static_cast<std::size_t>(k)] - info.offsets[k];
        rec.encoders.push_back({t, raw, 0});
      });
      (*mocap)->take_from_devices(key<msg::MocapSample>, [&](const msg::MocapSample& m, const auto&, const std::string& from) {
        if (from != dev) return;
        const double t = rel(m.timestamp());
        if (!rec.mocap.empty() && !(t > rec.mocap.back().t_s)) return;
        Eigen::Vector3d v;
        if (m.pose_valid()) {
          if (rec.device == calib::DeviceKind::kSpindle)
            v = Eigen::Vector3d(m.handle_axis()[0], m.handle_axis()[1], m.phi_rad());
          else
            v = Eigen::Vector3d(m.position_m()[0], m.position_m()[1], m.position_m()[2]);
        } else {
          std::vector<calib::MarkerObservation> obs;
          for (const auto& mk : m.markers())
            if (mk.visible())
              obs.push_back({mk.name().to_string(),
                             Eigen::Vector3d(mk.position_m()[0], mk.position_m()[1], mk.position_m()[2])});
          auto p = calib::pose_from_markers(rec.device, obs);
          if (!p) {
            ++mocap_skipped;
            return;
          }
          v = *p;
        }
        rec.mocap.push_back({t, v, 0});
      });
    }
    if (q.run_excitation()) {
      msg::ExerciseBlock hold;
      hold.mode(msg::EXERCISE_MODE_HOLD);
      command(dev, hold);  // quiet again, so the device can accept the result
    }
    if (info_[dev].version != info.version)
      return publish_failure(q, "the device's calibration changed during the capture; repeat the request");
    say(opt_.quiet, "serve",
        dev + ": captured " + std::to_string(rec.encoders.size()) + " device states, " +
            std::to_string(rec.mocap.size()) + " motion-capture samples (" + std::to_string(mocap_skipped) +
            " without the markers needed)");

    if (!opt_.dump_dir.empty()) {
      const std::string path = opt_.dump_dir + "/" + dev + "-" + q.request_id().to_string() + ".csv";
      if (auto ok = calib::write_pose_csv_file(path, rec); !ok)
        say(opt_.quiet, "serve", "capture not written: " + ok.error().message);
      else
        say(opt_.quiet, "serve", "capture written to " + path);
    }
    progress(q, msg::CALIBRATION_PHASE_FITTING, T, T, false, rec.encoders.size(), rec.mocap.size());
    calib::CalibrationOptions co;
    co.fit_time_offset = q.fit_time_offset();
    co.fit_geometry = q.fit_geometry();
    auto s = calib::calibrate(rec, co);
    if (!s) return publish_failure(q, s.error().message);
    msg::CalibrationResult r;
    r.status(s->outcome == calib::CalibrationOutcome::kSucceeded ? msg::CALIBRATION_SUCCEEDED
             : s->outcome == calib::CalibrationOutcome::kRefused ? msg::CALIBRATION_REFUSED
                                                                 : msg::CALIBRATION_FAILED);
    r.message(s->message.substr(0, 255));
    for (std::size_t k = 0; k < 3; ++k) {
      const auto i = static_cast<Eigen::Index>(k);
      r.offsets_si()[k] = s->offsets_si[i];
      r.offsets_stddev_si()[k] = s->offsets_stddev_si[i];
      r.rms_before_si()[k] = s->rms_before_si[i];
      r.rms_after_si()[k] = s->rms_after_si[i];
      r.frame_translation_m()[k] = s->frame_translation_m[i];
    }
    r.frame_rotation_wxyz({s->frame_rotation.w(), s->frame_rotation.x(), s->frame_rotation.y(), s->frame_rotation.z()});
    r.time_offset_s(s->time_offset_s);
    r.iterations(static_cast<std::uint32_t>(std::max(0, s->iterations)));
    r.samples(static_cast<std::uint32_t>(s->samples));
    r.outliers(static_cast<std::uint32_t>(s->outliers));
    r.termination(s->termination.substr(0, 63));
    say(opt_.quiet, "serve", dev + ": " + s->BriefReport());
    publish(q, r);
  }

  ServeOptions opt_;
  const std::atomic<bool>& stop_;
  std::unique_ptr<dds::Participant> part_;
  std::unique_ptr<dds::Reader<msg::CalibrationRequestPubSubType>> r_req_;
  std::unique_ptr<dds::Reader<msg::DeviceInfoPubSubType>> r_info_;
  std::map<std::string, DeviceWriters> writers_;  // per device, see device_writers()
  std::uint64_t foreign_requests_ = 0, foreign_infos_ = 0;
  std::map<std::string, InfoSnapshot> info_;
  std::map<std::string, std::uint32_t> last_version_;
  std::deque<msg::CalibrationRequest> queue_;
};

Eigen::Matrix3d exp_so3(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a < 1e-300) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
}

}  // namespace

int serve(const ServeOptions& opt, const std::atomic<bool>& stop) {
  // Destroyed (entities deleted) before return, on this thread.
  Server s(opt, stop);
  return s.run();
}

Eigen::Vector3d true_offsets_si(const Eigen::Vector3d& u, bool ulrr) {
  return {deg_to_rad(u[0]), deg_to_rad(u[1]), ulrr ? mm_to_m(u[2]) : deg_to_rad(u[2])};
}

int mocap_sim(const MocapSimOptions& opt, const std::atomic<bool>& stop) {
  auto po = dds::options_from_environment({});
  if (!po) {
    log::error("mocap-sim: %s", po.error().message.c_str());
    return 1;
  }
  if (opt.dds_domain >= 0) po->domain_id = opt.dds_domain;
  po->profile = opt.dds_profile;
  po->name = "rehab-calibrate/mocap-sim";
  auto p = dds::Participant::create(*po);
  if (!p) {
    log::error("mocap-sim: %s", p.error().message.c_str());
    return 1;
  }
  if (auto ok = dds::partition::check_device_id(opt.device_id); !ok) {
    log::error("mocap-sim: --device-id: %s", ok.error().message.c_str());
    return 1;
  }
  // The simulated camera observes one device: all in that device's partition.
  const dds::EndpointOptions own{.partitions = {dds::partition::device(opt.device_id)}};
  auto st = (*p)->reader<msg::DeviceStatePubSubType>(dds::topic::kDeviceState, "device_state", own);
  auto in = (*p)->reader<msg::DeviceInfoPubSubType>(dds::topic::kDeviceInfo, "device_info", own);
  auto w = (*p)->writer<msg::MocapSamplePubSubType>(dds::topic::kMocap, "mocap", own);
  if (!st || !in || !w) {
    log::error("mocap-sim: %s",
                 (!st ? st.error() : !in ? in.error() : w.error()).message.c_str());
    return 1;
  }
  say(opt.quiet, "mocap-sim", "observing " + opt.device_id);
  const kin::SpindleKinematics spindle;
  const kin::UlrrKinematics ulrr;
  const Eigen::Matrix3d Rf = exp_so3(opt.frame_rotvec_rad);  // device <- mocap
  std::mt19937_64 g(opt.seed);
  auto uniform = [&] { return (static_cast<double>(g() >> 11) + 0.5) * (1.0 / 9007199254740992.0); };
  std::normal_distribution<double> normal(0.0, 1.0);
  bool have_info = false;
  msg::DeviceModel model = msg::DEVICE_MODEL_UNKNOWN;
  Eigen::Vector3d applied = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R_seed = Eigen::Matrix3d::Identity();
  std::uint64_t frame = 0, count = 0, published = 0, fk_failed = 0;
  msg::MocapSample m;
  m.source_id(opt.source_id);
  m.device_id(opt.device_id);
  const auto t_end = std::chrono::steady_clock::now() +
                     std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                         std::chrono::duration<double>(opt.duration_s > 0.0 ? opt.duration_s : 1e9));
  while (!stop.load() && std::chrono::steady_clock::now() < t_end) {
    (*st)->wait(50ms);
    (*in)->take([&](const msg::DeviceInfo& i, const auto&) {
      if (i.device_id().to_string() != opt.device_id) return;
      have_info = true;
      model = i.model();
      for (int k = 0; k < 3; ++k) applied[k] = i.calibration_offsets_si()[static_cast<std::size_t>(k)];
    });
    (*st)->take([&](const msg::DeviceState& s, const auto&) {
      if (!have_info || s.device_id().to_string() != opt.device_id) return;
      if (count++ % static_cast<std::uint64_t>(std::max(1, opt.every)) != 0) return;
      Eigen::Vector3d q;
      const Eigen::Vector3d truth = true_offsets_si(opt.offsets_user, model == msg::DEVICE_MODEL_ULRR);
      for (int k = 0; k < 3; ++k) q[k] = s.joint_position_si()[static_cast<std::size_t>(k)] - applied[k] + truth[k];
      calib::DeviceKind dk = calib::DeviceKind::kSpindle;
      Eigen::Vector3d pose;
      if (model == msg::DEVICE_MODEL_SPINDLE) {
        dk = calib::DeviceKind::kSpindle;
        auto fk = spindle.forward(q, R_seed);
        if (!fk) {
          // Lost track (start-up, a jump): restart from the device's own pose.
          R_seed = kin::rotation_from_pose({s.pose_x(), s.pose_y(), s.pose_phi_rad()});
          fk = spindle.forward(q, R_seed);
        }
        if (!fk) {
          ++fk_failed;
          return;
        }
        R_seed = fk->rotation;
        const Eigen::Vector3d n(normal(g), normal(g), normal(g));
        const Eigen::Matrix3d Rm = exp_so3(n * deg_to_rad(opt.noise_deg)) * Rf.transpose() * fk->rotation;
        const kin::SpindlePose sp = kin::pose_from_rotation(Rm);
        pose = Eigen::Vector3d(sp.x, sp.y, sp.phi_rad);
        const Eigen::Vector3d z = Rm.col(2);
        m.handle_axis({z[0], z[1], z[2]});
        m.phi_rad(sp.phi_rad);
        m.position_m({0.0, 0.0, 0.0});
      } else if (model == msg::DEVICE_MODEL_ULRR) {
        dk = calib::DeviceKind::kUlrr;
        kin::UlrrJoints j;
        j.theta_rad = kin::UlrrAngles(q[0], q[1]);
        j.lift_m = q[2];
        auto fk = ulrr.forward(j);
        if (!fk) {
          ++fk_failed;
          return;
        }
        pose = *fk + Eigen::Vector3d(normal(g), normal(g), normal(g)) * mm_to_m(opt.noise_mm);
        m.position_m({pose[0], pose[1], pose[2]});
        m.handle_axis({0.0, 0.0, 1.0});
        m.phi_rad(0.0);
      } else {
        return;
      }
      m.frame(++frame);
      m.timestamp(s.timestamp());
      m.markers().clear();
      for (const auto& o : calib::markers_from_pose(dk, pose)) {
        msg::Marker mk;
        mk.name(o.name);
        mk.position_m({o.p_m[0], o.p_m[1], o.p_m[2]});
        const bool needed = o.name.rfind("base", 0) != 0;
        mk.visible(!(needed && uniform() < opt.dropout));
        m.markers().push_back(mk);
      }
      m.pose_valid(!opt.markers_only);
      if ((*w)->write(m)) ++published;
    });
  }
  say(opt.quiet, "mocap-sim",
      "published " + std::to_string(published) + " samples (" + std::to_string(fk_failed) + " without a pose)");
  return 0;
}

}  // namespace rehab::calibsvc
