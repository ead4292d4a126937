#include "clinic/dds/dds_link.hpp"

#include <cstdio>
#include <tuple>
#include <vector>

#include "device/core/clock.hpp"
#include "device/core/log.hpp"
#include "device/core/document_limits.hpp"
#include "clinic/dds/idl_convert.hpp"
#include "device/dds/silence_ladder.hpp"

namespace rehab::clinic {

struct DdsLink::Impl {
  ClinicCore& core;
  DdsLinkOptions options;
  std::unique_ptr<dds::Participant> participant;
  // One prescription writer per device, in that device's partition
  // (docs/deployment.md section 2: a writer in several device partitions
  // would deliver one patient's prescription to every listed device).
  // Created by the link thread when the device's DeviceInfo first arrives
  // (poll) or at its first prescription (reconcile), never in a callback.
  std::map<std::string, std::unique_ptr<dds::Writer<msg::PrescriptionPubSubType>>> prescriptions;
  mutable std::mutex writers_mutex;  // guards adding to `prescriptions` against matched_devices()
  std::unique_ptr<dds::Writer<msg::HeartbeatPubSubType>> heartbeat;
  std::unique_ptr<dds::Reader<msg::PrescriptionAckPubSubType>> acks;
  std::unique_ptr<dds::Reader<msg::DeviceInfoPubSubType>> infos;
  std::unique_ptr<dds::Reader<msg::DeviceStatusPubSubType>> statuses;
  std::unique_ptr<dds::Reader<msg::SessionSummaryPubSubType>> summaries;
  std::unique_ptr<dds::Reader<msg::RecordingProgressPubSubType>> progress;
  // Calibration (Calibrations, clinic/service/calibrations.hpp): a request
  // writer and a command writer (accept) per device, in its partition, made
  // with its prescription writer; progress, results and the devices'
  // notices (a refused calibration) read through device/*.
  struct CalibrationWriters {
    std::unique_ptr<dds::Writer<msg::CalibrationRequestPubSubType>> request;
    std::unique_ptr<dds::Writer<msg::ExerciseCommandPubSubType>> command;
  };
  std::map<std::string, CalibrationWriters> calibration_writers;
  std::unique_ptr<dds::Reader<msg::CalibrationProgressPubSubType>> cal_progress;
  std::unique_ptr<dds::Reader<msg::CalibrationResultPubSubType>> cal_results;
  std::unique_ptr<dds::Reader<msg::FaultEventPubSubType>> faults;
  // Requests and accepts not written yet: until a reader has matched (a
  // volatile sample written before would be lost), at most kDeliverWithin.
  std::vector<std::pair<CalibrationOutgoing, std::chrono::steady_clock::time_point>> cal_pending;
  static constexpr std::chrono::seconds kDeliverWithin{5};
  // What the topic carries per device: (id, version, active, language).
  std::map<std::string, std::tuple<std::string, std::uint32_t, bool, std::string>> written;
  std::uint64_t heartbeat_seq = 0;
  // Matched-but-silent devices (link thread only): a ladder per device
  // whose DeviceStatus writer was matched, and when its status last came.
  std::map<std::string, dds::SilenceLadder> ladders;
  std::map<std::string, std::int64_t> status_heard_ns;  // CLOCK_MONOTONIC
  std::map<std::string, std::pair<std::uint64_t, std::int64_t>> last_status;  // status_sequence, published
  std::map<std::string, std::int64_t> last_info;  // source time stamp of the last DeviceInfo taken
  mutable std::mutex stats_mutex;
  DdsLinkStats stats;

  explicit Impl(ClinicCore& c, DdsLinkOptions o) : core(c), options(std::move(o)) {}

  // Every line here is a problem the link works around (it retries, drops a
  // sample): a warning in the journal.
  void log(const std::string& line) const { rehab::log::warning("dds: %s", line.c_str()); }

  // Every device's target (the full scan, every reconcile_period). Changes
  // handed over before it are in what it reads (they are handed after their
  // commit): dropped, so an older handed version never follows a newer one
  // that another process wrote to the same database.
  void reconcile() {
    (void)core.deliveries().take_changes();
    for (const rx::PrescriptionVersion& v : core.deliveries().publication_targets()) publish(v);
  }

  // Only the targets that changed since the last call (a new version, a
  // revocation, a refusal), handed over by the core: no scan of the devices.
  void publish_changes() {
    for (const rx::PrescriptionVersion& v : core.deliveries().take_changes()) publish(v);
  }

  // Writes v to its device's instance unless the topic carries it already.
  void publish(const rx::PrescriptionVersion& v) {
    // The patient's language is part of it: a changed language is written
    // again with the version in force (found by the next reconcile).
    const auto key = std::make_tuple(v.id, v.version, v.active, v.language);
    auto it = written.find(v.device_id);
    if (it != written.end() && it->second == key) return;
    auto* writer = prescription_writer(v.device_id);
    if (writer == nullptr) {
      std::lock_guard<std::mutex> lock(stats_mutex);
      ++stats.write_failures;
      return;
    }
    const msg::Prescription sample = to_idl(v);
    if (writer->write(sample)) {
      written[v.device_id] = key;
      core.deliveries().mark_published(v, utc_ns());
      std::lock_guard<std::mutex> lock(stats_mutex);
      ++stats.prescriptions_written;
    } else {
      log("cannot write prescription " + v.id + " v" + std::to_string(v.version) + " for " + v.device_id +
          " (will retry)");
      std::lock_guard<std::mutex> lock(stats_mutex);
      ++stats.write_failures;
    }
  }

  // The writer of one device's partition, made on first use; null (logged)
  // when the id cannot name a partition or DDS refuses the writer.
  dds::Writer<msg::PrescriptionPubSubType>* prescription_writer(const std::string& device_id) {
    if (auto it = prescriptions.find(device_id); it != prescriptions.end()) return it->second.get();
    if (auto ok = dds::partition::check_device_id(device_id); !ok) {
      log("cannot publish to device: " + ok.error().message);
      return nullptr;
    }
    auto w = participant->writer<msg::PrescriptionPubSubType>(
        dds::topic::kPrescription, "prescription", {.partitions = {dds::partition::device(device_id)}});
    if (!w) {
      log("cannot create the prescription writer of " + device_id + ": " + w.error().message + " (will retry)");
      return nullptr;
    }
    std::lock_guard<std::mutex> lock(writers_mutex);
    return prescriptions.emplace(device_id, std::move(*w)).first->second.get();
  }

  // Samples read through device/* whose key is not their writer's device
  // are dropped by take_from_devices; say so once per new batch of drops.
  void report_foreign(const char* topic, std::uint64_t now, std::uint64_t& seen) const {
    if (now == seen) return;
    log(std::string("dropped ") + std::to_string(now - seen) + " " + topic +
        " sample(s) whose device id is not their writer's partition");
    seen = now;
  }
  std::uint64_t foreign_infos = 0, foreign_acks = 0, foreign_statuses = 0;
  std::uint64_t foreign_cal_progress = 0, foreign_cal_results = 0, foreign_faults = 0;

  // One device's calibration writers, made on first use on this thread;
  // null (logged) when DDS refuses them.
  CalibrationWriters* calibration_writer(const std::string& device_id) {
    if (auto it = calibration_writers.find(device_id); it != calibration_writers.end()) return &it->second;
    if (auto ok = dds::partition::check_device_id(device_id); !ok) return nullptr;
    const dds::EndpointOptions own{.partitions = {dds::partition::device(device_id)}};
    auto rq = participant->writer<msg::CalibrationRequestPubSubType>(dds::topic::kCalibrationRequest,
                                                                     "calibration_request", own);
    auto cmd = participant->writer<msg::ExerciseCommandPubSubType>(dds::topic::kCommand, "command", own);
    if (!rq || !cmd) {
      log("cannot create the calibration writers of " + device_id + ": " + (!rq ? rq.error() : cmd.error()).message +
          " (will retry)");
      return nullptr;
    }
    return &calibration_writers.emplace(device_id, CalibrationWriters{std::move(*rq), std::move(*cmd)}).first->second;
  }

  // Writes what Calibrations handed over once its reader is there.
  void send_calibrations() {
    const auto now = std::chrono::steady_clock::now();
    for (CalibrationOutgoing& o : core.calibrations().take_outgoing()) cal_pending.emplace_back(std::move(o), now + kDeliverWithin);
    std::vector<std::pair<CalibrationOutgoing, std::chrono::steady_clock::time_point>> keep;
    for (auto& [o, deadline] : cal_pending) {
      const bool request = o.kind == CalibrationOutgoing::Kind::kRequest;
      CalibrationWriters* w = calibration_writer(o.device_id);
      const bool matched = w != nullptr && (request ? w->request->matched() : w->command->matched()) > 0;
      if (matched) {
        const bool sent = request ? w->request->write(calibration_request_to_idl(o))
                                     : w->command->write(calibration_accept_to_idl(o));
        if (sent) {
          core.calibrations().on_sent(o);
          continue;
        }
      }
      if (now >= deadline) {
        core.calibrations().on_undelivered(
            o, request ? "no calibration service is reachable for " + o.device_id + " (is rehab-calibrate serve running?)"
                       : "device " + o.device_id + " does not read commands (is it running?)");
        continue;
      }
      keep.emplace_back(std::move(o), deadline);
    }
    cal_pending.swap(keep);
  }

  void poll() {
    std::size_t n_acks = 0, n_infos = 0, n_statuses = 0, n_summaries = 0, n_progress = 0;
    std::vector<std::string> announced;
    n_infos = infos->take_from_devices([](const msg::DeviceInfo& m) { return m.device_id().to_string(); },
                                       [&](const msg::DeviceInfo& m, const dds::fdds::SampleInfo& si,
                                           const std::string& device) {
                                         // A recreated reader gets each device's DeviceInfo
                                         // again (transient-local): not a sign of life.
                                         const std::int64_t written_at = si.source_timestamp.to_ns();
                                         auto [it, fresh] = last_info.try_emplace(device, written_at);
                                         if (!fresh && it->second == written_at) return;
                                         it->second = written_at;
                                         core.fleet().on_device_info(from_idl(m, utc_ns()));
                                         core.calibrations().on_device_calibration(device, m.calibration_version());
                                         if (prescriptions.find(device) == prescriptions.end())
                                           announced.push_back(device);
                                       });
    // A device's prescription writer is made when the device first appears,
    // not at its first prescription: with DDS-Security over TCP a new
    // endpoint takes seconds to match, which the first prescription of every
    // device waited for (50-device load bench: 14 of 98 delivered in 120 s).
    // Made here, on the link thread, after the take: never in a callback.
    for (const std::string& device : announced) {
      (void)prescription_writer(device);
      (void)calibration_writer(device);
    }
    n_acks = acks->take_from_devices([](const msg::PrescriptionAck& m) { return m.device_id().to_string(); },
                                     [&](const msg::PrescriptionAck& m, const dds::fdds::SampleInfo&,
                                         const std::string&) { core.deliveries().on_ack(from_idl(m)); });
    // Keep-last 1 per device: at most one status per device per poll.
    std::map<std::string, LiveState> latest;
    n_statuses = statuses->take_from_devices([](const msg::DeviceStatus& m) { return m.device_id().to_string(); },
                                             [&](const msg::DeviceStatus& m, const dds::fdds::SampleInfo&,
                                                 const std::string& device) {
                                               // A recreated reader gets the newest status again
                                               // (transient-local): a repeat is not the device heard.
                                               const auto key = std::make_pair(m.status_sequence(),
                                                                               m.published().utc_ns());
                                               auto [it, fresh] = last_status.try_emplace(device, key);
                                               if (!fresh && it->second == key) return;
                                               it->second = key;
                                               status_heard_ns[device] = mono_ns();
                                               latest[device] = from_idl(m, utc_ns());
                                             });
    report_foreign("device_info", infos->dropped_foreign(), foreign_infos);
    report_foreign("prescription_ack", acks->dropped_foreign(), foreign_acks);
    report_foreign("device_status", statuses->dropped_foreign(), foreign_statuses);
    for (const auto& [id, s] : latest) core.fleet().on_device_state(id, s);
    (void)cal_progress->take_from_devices(
        [](const msg::CalibrationProgress& m) { return m.device_id().to_string(); },
        [&](const msg::CalibrationProgress& m, const dds::fdds::SampleInfo&, const std::string& device) {
          core.calibrations().on_progress(device, from_idl(m));
        });
    (void)cal_results->take_from_devices(
        [](const msg::CalibrationResult& m) { return m.device_id().to_string(); },
        [&](const msg::CalibrationResult& m, const dds::fdds::SampleInfo&, const std::string& device) {
          core.calibrations().on_result(device, from_idl(m));
        });
    // Only the notices (code NONE): a refused calibration says why there.
    (void)faults->take_from_devices([](const msg::FaultEvent& m) { return m.device_id().to_string(); },
                                    [&](const msg::FaultEvent& m, const dds::fdds::SampleInfo&, const std::string& device) {
                                      if (m.code() == msg::FAULT_NONE)
                                        core.calibrations().on_device_notice(device, m.message().to_string());
                                    });
    report_foreign("calibration_progress", cal_progress->dropped_foreign(), foreign_cal_progress);
    report_foreign("calibration_result", cal_results->dropped_foreign(), foreign_cal_results);
    report_foreign("fault", faults->dropped_foreign(), foreign_faults);
    n_summaries = summaries->take([&](const msg::SessionSummary& m, const dds::fdds::SampleInfo&) {
      core.prescriptions().on_session(from_idl(m, utc_ns()));
    });
    n_progress = progress->take([&](const msg::RecordingProgress& m, const dds::fdds::SampleInfo&) {
      core.fleet().on_recording_progress(m.device_id().to_string(), from_idl(m));
    });
    std::lock_guard<std::mutex> lock(stats_mutex);
    stats.acks += n_acks;
    stats.device_infos += n_infos;
    stats.device_statuses += n_statuses;
    stats.session_summaries += n_summaries;
    stats.recording_progress += n_progress;
  }

  // The readers of what every device writes to the clinic, in device/*.
  template <class PubSub>
  Result<std::unique_ptr<dds::Reader<PubSub>>> device_reader(const char* topic, const char* profile) {
    return participant->reader<PubSub>(topic, profile, {.partitions = {dds::partition::kAllDevices}});
  }
  Status make_status_reader() {
    auto r = device_reader<msg::DeviceStatusPubSubType>(dds::topic::kDeviceStatus, "device_status");
    if (!r) return tl::unexpected(r.error());
    statuses = std::move(*r);
    return {};
  }
  Status make_device_readers() {
    auto a = device_reader<msg::PrescriptionAckPubSubType>(dds::topic::kPrescriptionAck, "prescription_ack");
    if (!a) return tl::unexpected(a.error());
    auto i = device_reader<msg::DeviceInfoPubSubType>(dds::topic::kDeviceInfo, "device_info");
    if (!i) return tl::unexpected(i.error());
    if (auto s = make_status_reader(); !s) return s;
    acks = std::move(*a);
    infos = std::move(*i);
    return {};
  }

  // Every device whose DeviceStatus writer is matched gets a ladder; each
  // ladder's step recreates readers (once per call however many devices
  // are due): step 1 the DeviceStatus reader, later steps every device
  // reader. Recreated readers receive the transient-local samples of every
  // device again, which the fleet and the deliveries take as repeats.
  // The calibration readers (progress, results, faults) are not among them:
  // the ladder's evidence is a silent DeviceStatus, which says nothing of
  // rehab-calibrate serve, and the participant is never recreated here, so
  // those readers stay matched and keep what they have not yet taken.
  void supervise_devices() {
    const std::int64_t now = mono_ns();
    const std::set<std::string> matched = statuses->matched_devices();
    const dds::SilenceLadderOptions lo{
        .silence_ns = static_cast<std::int64_t>(options.device_silence.count()) * 1'000'000,
        .max_backoff_ns = static_cast<std::int64_t>(options.device_recovery_max.count()) * 1'000'000,
        .participant_steps = false,
        .climb_unmatched = false};  // a home that went away is offline, not silent
    for (const std::string& d : matched) ladders.try_emplace(d, lo);
    std::uint32_t need = 0;  // 1: the status reader, 2: every device reader
    std::vector<std::pair<std::string, dds::SilenceLadder*>> stepped;
    for (auto& [device, l] : ladders) {
      const auto heard = status_heard_ns.find(device);
      const dds::RecoveryAction a =
          l.poll(now, matched.count(device) != 0, heard == status_heard_ns.end() ? 0 : heard->second);
      if (l.recovered_now()) {
        std::lock_guard<std::mutex> lock(stats_mutex);
        ++stats.devices_recovered;
      }
      if (l.recovered_now() || l.abandoned_now()) core.fleet().on_link_heard(device, l.recovered_now());
      if (a == dds::RecoveryAction::kNone) continue;
      need = std::max(need, l.step() == 1 ? 1u : 2u);
      stepped.emplace_back(device, &l);
    }
    if (need == 0) return;
    const Status made = need == 1 ? make_status_reader() : make_device_readers();
    const std::string action = !made ? "cannot recreate the device readers: " + made.error().message
                               : need == 1 ? "DeviceStatus reader recreated"
                                           : "DeviceStatus, DeviceInfo and PrescriptionAck readers recreated";
    {
      std::lock_guard<std::mutex> lock(stats_mutex);
      ++stats.reader_recreations;
    }
    for (const auto& [device, l] : stepped)
      core.fleet().on_link_silent(device, l->step(), static_cast<double>(l->silent_ns()) * 1e-9, action);
  }

  void beat() {
    msg::Heartbeat h;
    h.participant_id(options.participant_id);
    h.role("clinic");
    h.heartbeat_sequence(++heartbeat_seq);
    msg::Stamp s;
    s.utc_ns(utc_ns());
    s.mono_ns(mono_ns());
    h.timestamp(s);
    heartbeat->write(h);
    std::lock_guard<std::mutex> lock(stats_mutex);
    ++stats.heartbeats;
  }
};

Result<std::unique_ptr<DdsLink>> DdsLink::start(ClinicCore& core, const DdsLinkOptions& options) {
  if (options.participant_id.empty() || options.participant_id.size() > 32)
    return error("DDS participant id must have 1..32 characters, got '" + options.participant_id + "'");
  if (options.heartbeat_period.count() <= 0 || options.reconcile_period.count() <= 0 || options.poll_period.count() <= 0)
    return error("DDS heartbeat, reconcile and poll periods must be positive");
  if (options.device_silence.count() < 0 ||
      (options.device_silence.count() > 0 && options.device_recovery_max < options.device_silence))
    return error("the device silence deadline must be >= 0 and at most the recovery back-off's maximum, got " +
                 std::to_string(options.device_silence.count()) + " ms and " +
                 std::to_string(options.device_recovery_max.count()) + " ms");
  auto impl = std::make_unique<Impl>(core, options);
  auto p = dds::Participant::create(options.participant);
  if (!p) return tl::unexpected(p.error());
  impl->participant = std::move(*p);
  auto& part = *impl->participant;
  // Partitions of the permissions model (docs/deployment.md section 2), in
  // every profile: prescriptions per device (prescription_writer), device
  // data read through device/*, the heartbeat in "clinic", the recorder's
  // summaries and progress in "recorder".
  const dds::EndpointOptions devices{.partitions = {dds::partition::kAllDevices}};
  auto hw = part.writer<msg::HeartbeatPubSubType>(dds::topic::kHeartbeat, "heartbeat",
                                                  {.partitions = {dds::partition::kClinic}});
  if (!hw) return tl::unexpected(hw.error());
  impl->heartbeat = std::move(*hw);
  auto ar = part.reader<msg::PrescriptionAckPubSubType>(dds::topic::kPrescriptionAck, "prescription_ack", devices);
  if (!ar) return tl::unexpected(ar.error());
  impl->acks = std::move(*ar);
  auto ir = part.reader<msg::DeviceInfoPubSubType>(dds::topic::kDeviceInfo, "device_info", devices);
  if (!ir) return tl::unexpected(ir.error());
  impl->infos = std::move(*ir);
  auto sr = part.reader<msg::DeviceStatusPubSubType>(dds::topic::kDeviceStatus, "device_status", devices);
  if (!sr) return tl::unexpected(sr.error());
  impl->statuses = std::move(*sr);
  auto mr = part.reader<msg::SessionSummaryPubSubType>(dds::topic::kSessionSummary, "session_summary",
                                                       {.partitions = {dds::partition::kRecorder}});
  if (!mr) return tl::unexpected(mr.error());
  impl->summaries = std::move(*mr);
  auto pr = part.reader<msg::RecordingProgressPubSubType>(dds::topic::kRecordingProgress, "recording_progress",
                                                          {.partitions = {dds::partition::kRecorder}});
  if (!pr) return tl::unexpected(pr.error());
  impl->progress = std::move(*pr);
  auto cp = part.reader<msg::CalibrationProgressPubSubType>(dds::topic::kCalibrationProgress, "calibration_progress",
                                                            devices);
  if (!cp) return tl::unexpected(cp.error());
  impl->cal_progress = std::move(*cp);
  auto cr = part.reader<msg::CalibrationResultPubSubType>(dds::topic::kCalibrationResult, "calibration_result", devices);
  if (!cr) return tl::unexpected(cr.error());
  impl->cal_results = std::move(*cr);
  auto fr = part.reader<msg::FaultEventPubSubType>(dds::topic::kFault, "fault", devices);
  if (!fr) return tl::unexpected(fr.error());
  impl->faults = std::move(*fr);
  std::unique_ptr<DdsLink> link(new DdsLink(std::move(impl)));
  core.fleet().set_link_state(true, "domain " + std::to_string(options.participant.domain_id) + ", profile " +
                                options.participant.profile);
  core.calibrations().set_link(true);
  link->thread_ = std::thread([l = link.get()] { l->run(); });
  return link;
}

DdsLink::DdsLink(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

DdsLink::~DdsLink() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  impl_->core.fleet().set_link_state(false, "stopped");
  impl_->core.calibrations().set_link(false);
  // Endpoints before their participant.
  impl_->faults.reset();
  impl_->cal_results.reset();
  impl_->cal_progress.reset();
  impl_->calibration_writers.clear();
  impl_->progress.reset();
  impl_->summaries.reset();
  impl_->statuses.reset();
  impl_->infos.reset();
  impl_->acks.reset();
  impl_->heartbeat.reset();
  impl_->prescriptions.clear();
  impl_->participant.reset();
}

DdsLinkStats DdsLink::stats() const {
  std::lock_guard<std::mutex> lock(impl_->stats_mutex);
  return impl_->stats;
}

int DdsLink::matched_devices() const {
  // Called from other threads (the HTTP API) while the link thread may add
  // writers: read under the same lock reconcile() holds when adding.
  std::lock_guard<std::mutex> lock(impl_->writers_mutex);
  int n = 0;
  for (const auto& [id, w] : impl_->prescriptions) n += w->matched();
  return n;
}

void DdsLink::run() {
  using clock = std::chrono::steady_clock;
  Impl& s = *impl_;
  auto next_beat = clock::now();
  auto next_reconcile = clock::now();  // the first pass reconciles every device
  auto next_supervise = clock::now();
  while (!stop_) {
    try {
      s.poll();
    } catch (const std::exception& e) {
      // A sample that breaks a conversion or the store must not end the
      // clinic's link to every device: it is dropped, and said.
      s.log(std::string("a received sample could not be handled and was dropped: ") + doc::utf8_safe(e.what()));
    }
    const auto now = clock::now();
    if (now >= next_beat) {
      s.beat();
      next_beat += s.options.heartbeat_period;
      if (next_beat < now) next_beat = now + s.options.heartbeat_period;  // after a stall: no burst
    }
    if (now >= next_reconcile) {
      s.reconcile();
      next_reconcile = now + s.options.reconcile_period;
    }
    if (s.options.device_silence.count() > 0 && now >= next_supervise) {
      s.supervise_devices();
      next_supervise = now + std::chrono::milliseconds(100);
    }
    // After the full scan: a change handed over during it is at least as new
    // as what the scan read, so it is written last.
    s.publish_changes();
    s.send_calibrations();
    s.core.fleet().flush_last_seen();
    // Wake early when a prescription changed (it goes out at once).
    s.core.deliveries().wait_changes(s.options.poll_period);
  }
}

}  // namespace rehab::clinic
