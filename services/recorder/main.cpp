// rehab-recorder: stores every session of every device to the site database.
//
//   rehab-recorder [--db FILE] [--dds-domain N] [--dds-profile NAME] [--flush-ms MS]
//                  [--queue N] [--stats-s S] [--per-sample-state] [--sample-format blocks|rows]
//                  [--share-devices [--recorder-id ID] [--lease-ms MS]]
//
// Subscribes to device info, state, faults, commands, session events and
// prescriptions of all devices (partition "device/*", each sample checked
// against its writer's device partition); one thread per topic takes samples from its
// reader and pushes plain records into the Recorder (clinic/recording), which
// groups, detects gaps, batches and writes. Publishes a SessionSummary per
// session once its metrics are stored, and once a second per device what the
// store holds of it (RecordingProgress: its newest stored sample), which the
// clinic compares with the state it receives itself.
// SIGINT / SIGTERM: drain, commit, exit 0.
//
// State comes from rehab/device_state_batch (idl/state_batch.idl: ~10 samples
// per message; rehab-device publishes it beside the per-sample DeviceState).
// Why: a DDS message costs ~50 us of CPU to receive here, so 100 devices x
// 1 kHz cannot be received one sample per message on 2 cores. The samples of
// a batch go into the Recorder one by one, so gaps (per-sample sequence
// numbers), sessions and storage are as for single samples.
// Devices that publish no batches (older device software, third-party
// devices) are not recorded by default: reading rehab/device_state at all
// costs that per-message price for every device's every sample, batching or
// not (the reader receives them all), which is what the batch topic removes.
// --per-sample-state reads it too and records a device from it until its
// first batch arrives (clinic/recorder/state_sources.hpp): for a few such
// devices, or to compare with the old path (bench_recorder_ingest --batch 1).
// A kill -9 loses at most the last ~100 ms; a restart continues open sessions.
// --share-devices (PostgreSQL only): several recorders of one site divide the
// devices between them (rendezvous hashing of the device id over the live
// recorders, clinic/recording/shard.hpp); each records only its own, holding
// a lock per device in the database, and a recorder that stops or dies hands
// its devices to the others within its lease (kill -9: the next membership
// refresh, 0.5 s) plus one commit, the samples in between recorded as a gap.
// One site database has one recorder unless every recorder of it shares the
// devices: without --share-devices the writer holds the site's recorder lock
// exclusively (PostgreSQL: a session advisory lock; SQLite: an flock on
// <file>-recorder.lock), so a second recorder, or one with --share-devices,
// refuses to start (exit 3) naming the one that records it.
// A lost PostgreSQL connection is reconnected with backoff (PgStore): the
// samples meanwhile are held within the queue's and the pending batch's
// bounds, and what does not fit is stored as gaps.
// Exit codes (device/cli/options.hpp): 0 stopped cleanly, 64 bad usage, 3 database cannot be
// opened (or another recorder records it), 5 DDS set-up failed, 70 internal error (an exception, one line on stderr).
#include <pthread.h>
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>

#include "clinic/recording/recorder.hpp"
#include "clinic/pgsql/uri.hpp"
#include "clinic/recording/pg_store.hpp"
#include "clinic/recording/sqlite_store.hpp"
#include "device/core/clock.hpp"
#include "device/dds/dds.hpp"
#include "clinic/recorder/convert.hpp"
#include "clinic/recorder/state_sources.hpp"
#include "device/cli/options.hpp"
#include "device/core/log.hpp"
#include "device/core/main_guard.hpp"
#include "device/core/version.hpp"
#include "device/service/watchdog.hpp"

using namespace rehab;
using namespace std::chrono_literals;

namespace {

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }

// Device models (from DeviceInfo) and prescribed block counts (from the
// active prescription), shared between the reader threads.
class DeviceDirectory {
 public:
  void set_model(const std::string& d, recording::DeviceModel m) {
    std::lock_guard l(mu_);
    models_[d] = m;
  }
  recording::DeviceModel model(const std::string& d) const {
    std::lock_guard l(mu_);
    auto it = models_.find(d);
    return it == models_.end() ? recording::DeviceModel::kUnknown : it->second;
  }
  void set_blocks(const std::string& d, std::uint32_t n) {
    std::lock_guard l(mu_);
    blocks_[d] = n;
  }
  std::uint32_t blocks(const std::string& d) const {
    std::lock_guard l(mu_);
    auto it = blocks_.find(d);
    return it == blocks_.end() ? 0 : it->second;
  }

 private:
  mutable std::mutex mu_;
  std::map<std::string, recording::DeviceModel> models_;
  std::map<std::string, std::uint32_t> blocks_;
};

// One thread per reader of partition "device/*". A sample is recorded only
// when its key is the device of its writer's partition (the permissions bind
// the partition, not the key, to a device identity); others are dropped and
// reported, at most once per second per topic.
// batch: after a take that found samples, let the next ones gather for this
// long before waking again. For the state stream (1 kHz per device) waking
// per sample cost more CPU in thread switches than storing the sample; the
// reader's history holds 1 s per device, and the recorder commits every 50 ms.
template <class PubSub, class KeyOf, class F>
std::thread device_reader_thread(std::unique_ptr<rehab::dds::Reader<PubSub>>& reader, const char* topic, KeyOf key_of,
                                 F on_sample, std::chrono::milliseconds batch = 0ms) {
  return std::thread([&reader, topic, key_of, on_sample, batch]() mutable {
    {
      // "rd-<topic without device_>", at most 15 characters: what top -H and perf show.
      std::string_view t(topic);
      if (t.starts_with("device_")) t.remove_prefix(7);
      char name[16];
      std::snprintf(name, sizeof name, "rd-%.*s", static_cast<int>(t.size()), t.data());
      pthread_setname_np(pthread_self(), name);
    }
    std::uint64_t reported = 0;
    auto last_report = std::chrono::steady_clock::now() - 1s;
    auto take = [&] {
      const std::size_t n = reader->take_from_devices(key_of, [&](const auto& s, const auto& info, const std::string&) {
        on_sample(s, info);
      });
      const std::uint64_t dropped = reader->dropped_foreign();
      if (dropped != reported && std::chrono::steady_clock::now() - last_report >= 1s) {
        log::warning("dropped %llu %s sample(s) whose device id is not their writer's partition",
                     static_cast<unsigned long long>(dropped - reported), topic);
        reported = dropped;
        last_report = std::chrono::steady_clock::now();
      }
      return n;
    };
    while (!g_stop.load()) {
      // Take even when the wait timed out: a data-available trigger that races
      // with the previous take is not raised again, and a sample must never
      // sit in the reader's history until the next one arrives.
      reader->wait(20ms);
      const std::size_t n = take();
      if (n > 0 && batch > 0ms) std::this_thread::sleep_for(batch);
    }
    take();  // what arrived before the stop
  });
}

// "host/pid": which recorder a progress report comes from.
std::string recorder_identity() {
  char host[256] = {};
  if (gethostname(host, sizeof host - 1) != 0) host[0] = '\0';
  return std::string(host[0] ? host : "unknown") + "/" + std::to_string(getpid());
}

template <class Sample>
std::string sample_device_id(const Sample& s) {
  return s.device_id().to_string();
}

}  // namespace

static int run_main(int argc, char** argv) {
  CLI::App app{"rehab-recorder: stores every session of every device to the site database"};
  app.set_version_flag("--version", rehab::version::line("rehab-recorder"));
  cli::Style style(app, "rehab-recorder", log::Style::kService,
                   "  3   the database cannot be opened\n"
                   "  5   DDS cannot be set up\n");
  std::string db = recording::default_site_database();
  int domain = 0;
  std::string profile = "rehab_local";
  int flush_ms = 50;
  std::size_t queue = std::size_t{1} << 18;
  int stats_s = 10;
  bool per_sample_state = false;
  std::string sample_format = "blocks";
  bool share = false;
  std::string recorder_id;
  int lease_ms = 3000;
  style.db(app, db,
                 "site database: a SQLite file (default: $REHAB_DATA_DIR/site.db or /var/lib/rehablink/site/site.db) "
                 "or postgresql://user@host/db[?site=ID] (PostgreSQL)");
  style.dds_domain(app, domain, {"--domain"});
  style.dds_profile(app, profile, {"--profile"});
  app.add_option("--flush-ms", flush_ms, "commit at least this often (1..100 ms)")->check(CLI::Range(1, 100));
  app.add_option("--queue", queue, "queued state samples before dropping")->check(CLI::Range(1024, 1 << 26));
  app.add_option("--stats-s", stats_s, "print counters every S seconds (0: never)")->check(CLI::Range(0, 3600));
  app.add_flag("--per-sample-state", per_sample_state,
               "also read rehab/device_state, for devices that publish no state batches (costs ~50 us of CPU per "
               "sample of every device)");
  app.add_option("--sample-format", sample_format,
                 "how samples are stored: blocks (compressed, the default) or rows (one per sample, as before "
                 "blocks: for comparisons); both are always read")
      ->check(CLI::IsMember({"blocks", "rows"}));
  app.add_flag("--share-devices", share,
               "one of several recorders of this site: record only the devices rendezvous hashing gives this "
               "recorder among the live ones, and take over those of a recorder that stops (needs --db "
               "postgresql://...; every recorder of the site must use it)");
  app.add_option("--recorder-id", recorder_id,
                 "with --share-devices: this recorder's id, unique per site and stable across restarts, so that "
                 "it gets the same devices back (default: the host name)");
  app.add_option("--lease-ms", lease_ms,
                 "with --share-devices: a recorder that has not renewed its membership for this long is gone "
                 "and its devices move (a killed process's at once: its connection closes)")
      ->check(CLI::Range(500, 600000));
  if (auto rc = style.parse(argc, argv)) return *rc;

  // --db postgresql://... selects the PostgreSQL store (multi-site clinics); anything else is a SQLite file.
  const bool use_pg = rehab::pgsql::is_postgres_uri(db);
  const auto format = sample_format == "rows" ? recording::SampleFormat::kRows : recording::SampleFormat::kBlocks;
  if (share && !use_pg) {
    log::error("--share-devices needs a PostgreSQL site database (--db postgresql://...): a SQLite file has one writer");
    return cli::kUsage;
  }
  if (!share && (!recorder_id.empty() || app.count("--lease-ms") > 0)) {
    log::error("--recorder-id and --lease-ms are options of --share-devices");
    return cli::kUsage;
  }
  if (share && recorder_id.empty()) {
    char host[256] = {};
    if (gethostname(host, sizeof host - 1) != 0 || host[0] == '\0') {
      log::error("--share-devices: no host name; give --recorder-id");
      return cli::kUsage;
    }
    recorder_id = host;
  }
  // The writer's store is opened first, before any DDS traffic, so that a bad
  // file, an unreachable server or another recorder of the same site is
  // reported at once; the Recorder takes it as its writer's (the group
  // member holding the device locks, or the site's one recorder holding the
  // exclusive lock). The summariser's connection is a plain one.
  std::optional<recording::PgGroupOptions> group;
  if (share) group = recording::PgGroupOptions{recorder_id, std::chrono::milliseconds(lease_ms)};
  auto open_store = [db, use_pg, format](bool writer, const std::optional<recording::PgGroupOptions>& member)
      -> Result<std::unique_ptr<recording::SessionStore>> {
    if (use_pg) {
      recording::PgOptions po;
      po.sample_format = format;
      if (writer) {
        po.group = member;
        po.exclusive = !member;  // without --share-devices: the site's only recorder
      }
      auto s = recording::PgStore::open(db, po);
      if (!s) return tl::unexpected(s.error());
      return std::unique_ptr<recording::SessionStore>(std::move(*s));
    }
    recording::SqliteOptions so;
    so.sample_format = format;
    so.exclusive = writer;  // one recorder per file
    auto s = recording::SqliteStore::open(db, so);
    if (!s) return tl::unexpected(s.error());
    for (const auto& m : (*s)->restricted_modes()) log::warning("%s", m.c_str());
    return std::unique_ptr<recording::SessionStore>(std::move(*s));
  };
  const std::string db_shown = use_pg ? rehab::pgsql::redact_uri(db) : db;
  auto writer_store = std::make_shared<std::unique_ptr<recording::SessionStore>>();
  {
    auto w = open_store(true, group);
    if (!w) {
      log::error("%s", w.error().message.c_str());
      return 3;
    }
    *writer_store = std::move(*w);
  }
  auto store_factory = [writer_store, open_store]() -> Result<std::unique_ptr<recording::SessionStore>> {
    if (*writer_store) return std::move(*writer_store);  // the Recorder's first call: its writer
    return open_store(false, std::nullopt);
  };
  rehab::dds::ParticipantOptions popt;
  popt.domain_id = domain;
  popt.profile = profile;
  popt.name = "rehab-recorder";
  auto part = rehab::dds::Participant::create(popt);
  if (!part) {
    log::error("%s", part.error().message.c_str());
    return 5;
  }
  // Permissions model (docs/deployment.md section 2), in every profile:
  // everything of every device through "device/*"; the one output, the
  // session summaries, in the recorder's own partition.
  const rehab::dds::EndpointOptions all_devices{.partitions = {rehab::dds::partition::kAllDevices}};
  auto summary_writer = (*part)->writer<msg::SessionSummaryPubSubType>(
      rehab::dds::topic::kSessionSummary, "session_summary", {.partitions = {rehab::dds::partition::kRecorder}});
  auto progress_writer = (*part)->writer<msg::RecordingProgressPubSubType>(
      rehab::dds::topic::kRecordingProgress, "recording_progress", {.partitions = {rehab::dds::partition::kRecorder}});
  auto state_batch = (*part)->reader<msg::DeviceStateBatchPubSubType>(rehab::dds::topic::kDeviceStateBatch,
                                                                     "device_state_batch_recorder", all_devices);
  // Only with --per-sample-state: an unused reader would still receive (and pay for) every sample.
  Result<std::unique_ptr<rehab::dds::Reader<msg::DeviceStatePubSubType>>> state{nullptr};
  if (per_sample_state)
    state = (*part)->reader<msg::DeviceStatePubSubType>(rehab::dds::topic::kDeviceState, "device_state_recorder", all_devices);
  auto info = (*part)->reader<msg::DeviceInfoPubSubType>(rehab::dds::topic::kDeviceInfo, "device_info", all_devices);
  auto fault = (*part)->reader<msg::FaultEventPubSubType>(rehab::dds::topic::kFault, "fault", all_devices);
  auto command = (*part)->reader<msg::ExerciseCommandPubSubType>(rehab::dds::topic::kCommand, "command", all_devices);
  auto event = (*part)->reader<msg::SessionEventPubSubType>(rehab::dds::topic::kSessionEvent, "session_event", all_devices);
  auto rx = (*part)->reader<msg::PrescriptionPubSubType>(rehab::dds::topic::kPrescription, "prescription", all_devices);
  for (const auto* err : {summary_writer ? nullptr : &summary_writer.error(),
                          progress_writer ? nullptr : &progress_writer.error(), state ? nullptr : &state.error(),
                          state_batch ? nullptr : &state_batch.error(),
                          info ? nullptr : &info.error(), fault ? nullptr : &fault.error(),
                          command ? nullptr : &command.error(), event ? nullptr : &event.error(),
                          rx ? nullptr : &rx.error()}) {
    if (err) {
      log::error("%s", err->message.c_str());
      return 5;
    }
  }

  DeviceDirectory devices;
  std::mutex summary_mu;
  auto on_summary = [&](const recording::SessionInfo& s, const std::vector<recording::SummaryRecord>& rows) {
    const auto msg = recorder::to_summary(s, rows, devices.blocks(s.record.key.device_id));
    std::lock_guard l(summary_mu);
    if (!(*summary_writer)->write(msg)) {
      log::warning("could not publish the summary of %s", s.record.key.session_id.c_str());
    }
  };
  recording::RecorderOptions options;
  options.flush_interval = std::chrono::milliseconds(flush_ms);
  options.sample_capacity = queue;
  auto rec = recording::Recorder::start(store_factory, options, on_summary);
  if (!rec) {
    log::error("%s", rec.error().message.c_str());
    return 3;
  }
  auto& r = **rec;

  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);

  std::atomic<std::uint64_t> invalid{0};
  std::vector<std::thread> threads;
  std::atomic<std::uint64_t> batches{0};
  recorder::StateSources sources;  // --per-sample-state: which stream each device is recorded from
  std::vector<recording::StateSample> unpacked;  // the batch thread's, reused: no allocation per batch
  unpacked.reserve(16);
  threads.push_back(device_reader_thread(*state_batch, "device_state_batch", sample_device_id<msg::DeviceStateBatch>,
                                         [&](const msg::DeviceStateBatch& b, const rehab::dds::fdds::SampleInfo&) {
    batches.fetch_add(1, std::memory_order_relaxed);
    // DeviceInfo's model only when the batch names none (a map look-up per batch otherwise saved).
    const auto fallback = b.model() == msg::DEVICE_MODEL_UNKNOWN ? devices.model(b.device_id().to_string())
                                                                 : recording::DeviceModel::kUnknown;
    if (!recorder::to_records(b, fallback, unpacked)) {
      invalid.fetch_add(1);
      return;
    }
    if (!per_sample_state) {
      r.push(std::span<const recording::StateSample>(unpacked));  // one lock per batch; refused samples become gaps
      return;
    }
    sources.batch(b.device_id().to_string(), [&](bool handover, std::uint64_t last_single) {
      for (const auto& s : unpacked)
        if (!handover || s.sequence > last_single) r.push(s);
    });
  }, 5ms));
  if (per_sample_state) {
    threads.push_back(device_reader_thread(*state, "device_state", sample_device_id<msg::DeviceState>,
                                           [&](const msg::DeviceState& s, const rehab::dds::fdds::SampleInfo&) {
      auto rec_sample = recorder::to_record(s, devices.model(s.device_id().to_string()));
      if (!rec_sample) {
        invalid.fetch_add(1);
        return;
      }
      sources.single(rec_sample->device_id.view(), rec_sample->sequence, [&] { r.push(*rec_sample); });
    }, 5ms));
  }
  threads.push_back(device_reader_thread(*info, "device_info", sample_device_id<msg::DeviceInfo>, [&](const msg::DeviceInfo& d, const rehab::dds::fdds::SampleInfo&) {
    auto rd = recorder::to_record(d);
    devices.set_model(rd.device_id, rd.model);
    r.push(std::move(rd));
  }));
  threads.push_back(device_reader_thread(*fault, "fault", sample_device_id<msg::FaultEvent>, [&](const msg::FaultEvent& f, const rehab::dds::fdds::SampleInfo&) {
    r.push(recorder::to_record(f));
  }));
  threads.push_back(device_reader_thread(*command, "command", sample_device_id<msg::ExerciseCommand>, [&](const msg::ExerciseCommand& c, const rehab::dds::fdds::SampleInfo&) {
    r.push(recorder::to_record(c));
  }));
  threads.push_back(device_reader_thread(*event, "session_event", sample_device_id<msg::SessionEvent>, [&](const msg::SessionEvent& e, const rehab::dds::fdds::SampleInfo&) {
    r.push(recorder::to_record(e));
  }));
  threads.push_back(device_reader_thread(*rx, "prescription", sample_device_id<msg::Prescription>, [&](const msg::Prescription& p, const rehab::dds::fdds::SampleInfo&) {
    if (p.active()) devices.set_blocks(p.device_id().to_string(), static_cast<std::uint32_t>(p.blocks().size()));
    r.push(recorder::to_record(p, utc_ns()));
  }));
  if (share)
    log::notice("recording to %s (DDS domain %d, profile %s) as recorder '%s', sharing the devices with the site's "
                "other recorders (lease %d ms)",
                db_shown.c_str(), domain, profile.c_str(), recorder_id.c_str(), lease_ms);
  else
    log::notice("recording to %s (DDS domain %d, profile %s)", db_shown.c_str(), domain, profile.c_str());
  // systemd (Type=notify): the store is open and every reader is taking.
  rehab::device::sd_notify_message("READY=1");

  // What the store holds of each device, once a second, for the clinic to
  // compare with the state it receives itself (idl/recording.idl). Devices
  // not stored for five minutes are no longer reported.
  const std::string progress_id = recorder_identity();
  auto publish_progress = [&] {
    const std::int64_t now = utc_ns();
    for (const auto& p : r.stored_progress()) {
      if (now - p.stored_utc_ns > 300 * 1'000'000'000LL) continue;
      (void)(*progress_writer)->write(recorder::to_progress(p, progress_id, now, mono_ns()));
    }
  };
  auto last_stats = std::chrono::steady_clock::now();
  auto last_progress = last_stats;
  while (!g_stop.load()) {
    std::this_thread::sleep_for(100ms);
    if (std::chrono::steady_clock::now() - last_progress >= 1s) {
      last_progress = std::chrono::steady_clock::now();
      publish_progress();
    }
    if (stats_s > 0 && std::chrono::steady_clock::now() - last_stats >= std::chrono::seconds(stats_s)) {
      last_stats = std::chrono::steady_clock::now();
      const auto st = r.stats();
      log::info(
                   "samples accepted %llu stored %llu dropped %llu lost %llu (gaps %llu) idle %llu; "
                   "queue %zu (max %zu); state batches %llu; write failures %llu%s%s%s",
                   static_cast<unsigned long long>(st.samples_accepted),
                   static_cast<unsigned long long>(st.core.samples_batched),
                   static_cast<unsigned long long>(st.samples_dropped),
                   static_cast<unsigned long long>(st.core.samples_lost),
                   static_cast<unsigned long long>(st.core.gaps), static_cast<unsigned long long>(st.core.samples_idle),
                   st.queue_depth, st.queue_high_water, static_cast<unsigned long long>(batches.load()),
                   static_cast<unsigned long long>(st.write_failures),
                   share ? ("; devices held " + std::to_string(st.devices_held) + " of " +
                            std::to_string(st.members) + " recorders, taken over " +
                            std::to_string(st.devices_claimed) + ", handed on " + std::to_string(st.devices_released) +
                            ", samples of others " + std::to_string(st.samples_not_owned))
                               .c_str()
                         : "",
                   st.last_error.empty() ? "" : "; last error: ", st.last_error.c_str());
    }
  }
  for (auto& t : threads) t.join();
  r.flush(5s);
  r.wait_summaries(30s);
  r.stop();
  const auto st = r.stats();
  log::notice(
               "stopped; received %llu samples, stored %llu, idle %llu, duplicates %llu, dropped %llu, "
               "lost %llu in %llu gaps, %llu invalid; %llu state batches; queue high water %zu",
               static_cast<unsigned long long>(st.samples_accepted + st.samples_dropped),
               static_cast<unsigned long long>(st.core.samples_batched),
               static_cast<unsigned long long>(st.core.samples_idle), static_cast<unsigned long long>(st.core.duplicates),
               static_cast<unsigned long long>(st.samples_dropped), static_cast<unsigned long long>(st.core.samples_lost),
               static_cast<unsigned long long>(st.core.gaps), static_cast<unsigned long long>(invalid.load()),
               static_cast<unsigned long long>(batches.load()), st.queue_high_water);
  return 0;
}

int main(int argc, char** argv) {
  return rehab::guarded_main("rehab-recorder", [&] { return run_main(argc, argv); });
}
