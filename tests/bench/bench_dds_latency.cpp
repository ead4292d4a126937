// Latency of the device's state sample, from the control loop to a
// subscriber in another process, against raw Fast DDS publishing a sample of
// the same serialized size with the same QoS (the device_state profiles of
// rehab_profiles.xml), on one transport at a time.
//
//   bench_dds_latency --side platform|raw|raw-state --profile P [--profiles-extra XML] [--samples N]
//                     [--warmup-s W] [--out FILE] [--publisher-priority P] [--publisher-spin-us N]
//                     [--publisher-lead-us N] [--raw-priority P] [--subscriber-priority P]
//   bench_dds_latency --summarize FILE...        (the run files of run_bench_dds_latency.sh)
//   bench_dds_latency --role subscriber ...      (forked by the above)
//
// platform: DeviceService as rehab-device runs it (simulated SPINDLE, 1 kHz
//   loop, DeviceState at 1 kHz): the control thread stamps the sample with
//   its tick (DeviceState.timestamp.mono_ns, the scheduled wake-up; the
//   sample also carries that cycle's wake-up error), pushes it into the SPSC
//   queue, the publisher thread converts and writes it with the device's
//   writer; the subscriber reads it with rehab::dds::Reader (profile
//   device_state, partition device/*).
// raw: a DataWriter made directly with the Fast DDS API from the same
//   participant and endpoint profiles, a keyless type of the same serialized
//   size, a 1 kHz clock_nanosleep loop stamping CLOCK_MONOTONIC just before
//   write(); a raw DataReader waited on with a WaitSet, as rehab::dds::Reader
//   does. The writer thread gets its priority after the entities exist, as
//   the device's publisher thread does (Fast DDS's threads stay normal).
// raw-state: raw again, with the device's keyed DeviceState type instead of
//   the keyless one: what the type itself costs, apart from the platform.
// Latency = CLOCK_MONOTONIC on arrival (after take) - stamp; one host, so
// the clock is shared. Platform rows give it from the tick and from the
// loop's actual wake-up (tick + wake-up error), the one to compare with raw.
// Each sample is also split at Fast DDS's own stamps (SampleInfo
// source_timestamp: into the writer's history; reception_timestamp: into the
// reader's) and at the reading thread's wake-up: where the time goes after
// the platform's hand-off, on both sides alike.
// --subscriber-priority P (diagnostic) runs the subscriber process at
// SCHED_FIFO P, out of the reach of other processes' load.
// Each run prints one RESULT line: which libfastrtps the processes mapped,
// and the UDP datagrams and shared-memory segments of the network namespace
// during the measurement (which transport really carried the samples).
// Run inside deploy/netns-exec (tests/bench/run_bench_dds_latency.sh).
#include <dirent.h>
#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fastdds/dds/core/condition/WaitSet.hpp>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TopicDataType.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include "device/core/clock.hpp"
#include "device/dds/dds.hpp"
#include "device/service/device_service.hpp"
#include "rehab/msg/devicePubSubTypes.h"

namespace {

namespace fdds = eprosima::fastdds::dds;
using RC = eprosima::fastrtps::types::ReturnCode_t;

constexpr const char* kPlatformId = "bench-lat-plat";  // same length as kRawId: same serialized size
constexpr const char* kRawId = "bench-lat-raw0";
constexpr const char* kRawTopic = "bench/raw_state";
constexpr const char* kRawStateTopic = "bench/raw_device_state";  // raw-state: the device's own type

// ---------------------------------------------------------------- raw type

// A keyless sample of a chosen serialized size: CDR encapsulation, then the
// stamp, the sequence number and filler. The least a DataWriter can do.
struct RawSample {
  static constexpr std::size_t kMax = 4096;
  std::uint32_t size = 24;  // serialized bytes after the encapsulation (>= 24)
  std::int64_t stamp_mono_ns = 0;  // just before write()
  std::uint64_t seq = 0;
  std::int64_t tick_mono_ns = 0;  // the writer loop's scheduled wake-up
  unsigned char filler[kMax]{};
};

class RawType final : public fdds::TopicDataType {
 public:
  RawType() {
    setName("bench::RawSample");
    m_typeSize = 4 + RawSample::kMax;
    m_isGetKeyDefined = false;
  }
  bool serialize(void* data, eprosima::fastrtps::rtps::SerializedPayload_t* p) override {
    const auto* s = static_cast<const RawSample*>(data);
    if (p->max_size < 4 + s->size) return false;
    const unsigned char encap[4] = {0x00, 0x01, 0x00, 0x00};  // CDR little endian
    std::memcpy(p->data, encap, 4);
    std::memcpy(p->data + 4, &s->stamp_mono_ns, 8);
    std::memcpy(p->data + 12, &s->seq, 8);
    std::memcpy(p->data + 20, &s->tick_mono_ns, 8);
    std::memcpy(p->data + 28, s->filler, s->size - 24);
    p->length = 4 + s->size;
    p->encapsulation = CDR_LE;
    return true;
  }
  bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t* p, void* data) override {
    auto* s = static_cast<RawSample*>(data);
    if (p->length < 28 || p->length - 4 > RawSample::kMax) return false;
    s->size = p->length - 4;
    std::memcpy(&s->stamp_mono_ns, p->data + 4, 8);
    std::memcpy(&s->seq, p->data + 12, 8);
    std::memcpy(&s->tick_mono_ns, p->data + 20, 8);
    std::memcpy(s->filler, p->data + 28, s->size - 24);
    return true;
  }
  std::function<uint32_t()> getSerializedSizeProvider(void* data) override {
    return [data] { return 4 + static_cast<const RawSample*>(data)->size; };
  }
  void* createData() override { return new RawSample(); }
  void deleteData(void* data) override { delete static_cast<RawSample*>(data); }
  bool getKey(void*, eprosima::fastrtps::rtps::InstanceHandle_t*, bool) override { return false; }
};

// The serialized size of the device's DeviceState as the platform run writes it.
std::uint32_t device_state_size() {
  rehab::msg::DeviceState m;
  m.device_id(kPlatformId);
  rehab::msg::DeviceStatePubSubType t;
  return t.getSerializedSizeProvider(&m)();
}

// ---------------------------------------------------------------- probes

// The libfastrtps this process mapped (the build's RPATH, or what the loader found).
std::string mapped_fastrtps() {
  std::ifstream maps("/proc/self/maps");
  std::string line;
  while (std::getline(maps, line)) {
    const auto at = line.find('/');
    if (at != std::string::npos && line.find("libfastrtps.so", at) != std::string::npos) return line.substr(at);
  }
  return "?";
}

// UDP datagrams received in this network namespace (/proc/net/snmp).
long long udp_in_datagrams() {
  std::ifstream f("/proc/net/snmp");
  std::string header, values;
  while (std::getline(f, header)) {
    if (header.rfind("Udp:", 0) != 0) continue;
    std::getline(f, values);
    std::istringstream h(header), v(values);
    std::string name, val;
    while (h >> name && v >> val)
      if (name == "InDatagrams") return std::atoll(val.c_str());
  }
  return -1;
}

// Fast DDS shared-memory files in /dev/shm (netns-exec gives each run a private one).
int shm_segments() {
  int n = 0;
  if (DIR* d = opendir("/dev/shm")) {
    while (dirent* e = readdir(d))
      if (std::strncmp(e->d_name, "fastrtps_", 9) == 0 || std::strncmp(e->d_name, "fast_datasharing", 16) == 0) ++n;
    closedir(d);
  }
  return n;
}

// ---------------------------------------------------------------- subscriber

// Where one sample's time went, from Fast DDS's own stamps in SampleInfo
// (CLOCK_REALTIME, host-wide): source_timestamp is taken when write() adds
// the serialized change to the writer's history, reception_timestamp when
// the reader's receive thread has added it to the reader's history.
struct Stages {
  std::int64_t to_source = 0;       // start of the sample -> into the writer history (key, serialize)
  std::int64_t source_to_rx = 0;    // -> into the reader history (send, receive thread, key, insert)
  std::int64_t rx_to_wake = 0;      // -> the WaitSet's wait() returned in the reading thread
  std::int64_t wake_to_taken = 0;   // -> take returned the sample (deserialized)
};

struct Collected {
  std::vector<std::int64_t> from_tick;  // arrival - stamp
  std::vector<std::int64_t> from_wake;  // platform: arrival - (stamp + wake-up error); raw: = from_tick
  std::vector<Stages> stages;
  std::uint64_t gaps = 0;
  long long udp = 0;
  int shm = 0;
  std::uint32_t size = 0;
};

class Collector {
 public:
  Collector(std::size_t samples, double warmup_s) : samples_(samples), warmup_ns_(static_cast<std::int64_t>(warmup_s * 1e9)) {
    c_.from_tick.reserve(samples);
    c_.from_wake.reserve(samples);
    c_.stages.reserve(samples);
  }
  // Returns false when enough samples were collected.
  // tick: the writer loop's scheduled wake-up; start: when the sample's
  // latency counts from (platform: the loop's actual wake-up; raw: before write()).
  bool add(std::int64_t now, std::int64_t tick, std::int64_t start, std::uint64_t seq, std::uint32_t size,
           const Stages& st) {
    if (first_ == 0) first_ = now;
    if (now - first_ < warmup_ns_) {
      last_seq_ = seq;
      return true;
    }
    if (c_.from_tick.empty()) {
      udp0_ = udp_in_datagrams();
      c_.size = size;
    } else if (seq != last_seq_ + 1) {
      ++c_.gaps;
    }
    last_seq_ = seq;
    c_.from_tick.push_back(now - tick);
    c_.from_wake.push_back(now - start);
    c_.stages.push_back(st);
    if (c_.from_tick.size() == samples_ / 2) c_.shm = shm_segments();
    if (c_.from_tick.size() < samples_) return true;
    c_.udp = udp_in_datagrams() - udp0_;
    return false;
  }
  Collected& result() { return c_; }

 private:
  std::size_t samples_;
  std::int64_t warmup_ns_;
  std::int64_t first_ = 0;
  std::uint64_t last_seq_ = 0;
  long long udp0_ = 0;
  Collected c_;
};

// The stages of a sample taken now (mono, realtime: read together after
// take), whose latency counts from start_mono, the wait having returned at
// woke_mono.
Stages stages_of(const fdds::SampleInfo& info, std::int64_t start_mono, std::int64_t woke_mono, std::int64_t now_mono,
                 std::int64_t now_rt) {
  const std::int64_t rt_minus_mono = now_rt - now_mono;
  const std::int64_t source = info.source_timestamp.to_ns() - rt_minus_mono;
  const std::int64_t rx = info.reception_timestamp.to_ns() - rt_minus_mono;
  return {source - start_mono, rx - source, woke_mono - rx, now_mono - woke_mono};
}

std::int64_t realtime_ns() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

int subscriber(const std::string& side, const std::string& profile, std::size_t samples, double warmup_s,
               double timeout_s, const std::string& out, int priority) {
  if (priority > 0) {
    // Diagnostic: the reading thread and Fast DDS's threads of this
    // participant (created below, they inherit it) at SCHED_FIFO, out of
    // the reach of other processes' normal-priority load.
    sched_param sp{};
    sp.sched_priority = priority;
    if (pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp) != 0)
      std::fprintf(stderr, "subscriber: SCHED_FIFO refused\n");
  }
  Collector col(samples, warmup_s);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  bool more = true;
  if (side == "platform") {
    rehab::dds::ParticipantOptions po;
    po.name = "bench-lat-subscriber";
    po.profile = profile;
    auto p = rehab::dds::Participant::create(po);
    if (!p) {
      std::fprintf(stderr, "subscriber: %s\n", p.error().message.c_str());
      return 1;
    }
    auto r = (*p)->reader<rehab::msg::DeviceStatePubSubType>(rehab::dds::topic::kDeviceState, "device_state",
                                                             {.partitions = {rehab::dds::partition::kAllDevices}});
    if (!r) {
      std::fprintf(stderr, "subscriber: %s\n", r.error().message.c_str());
      return 1;
    }
    rehab::msg::DeviceStatePubSubType type;
    while (more && std::chrono::steady_clock::now() < deadline) {
      (*r)->wait(std::chrono::milliseconds(100));
      const std::int64_t woke = rehab::mono_ns();
      (*r)->take([&](const rehab::msg::DeviceState& s, const fdds::SampleInfo& info) {
        const std::int64_t now = rehab::mono_ns(), now_rt = realtime_ns();
        const std::int64_t start = s.timestamp().mono_ns() + s.loop_period_error_ns();
        if (more)
          more = col.add(now, s.timestamp().mono_ns(), start, s.sequence_number(),
                         type.getSerializedSizeProvider(const_cast<rehab::msg::DeviceState*>(&s))(),
                         stages_of(info, start, woke, now, now_rt));
      });
    }
  } else {
    const bool device_type = side == "raw-state";
    // Raw Fast DDS: the participant and reader QoS from the same profiles.
    auto* factory = fdds::DomainParticipantFactory::get_instance();
    if (factory->load_XML_profiles_file(rehab::dds::default_profiles_file()) != RC::RETCODE_OK) return 1;
    fdds::DomainParticipantQos pq;
    if (factory->get_participant_qos_from_profile(profile, pq) != RC::RETCODE_OK) return 1;
    pq.name("bench-lat-raw-subscriber");
    fdds::DomainParticipant* part = factory->create_participant(0, pq);
    if (part == nullptr) return 1;
    fdds::TypeSupport ts(device_type ? static_cast<fdds::TopicDataType*>(new rehab::msg::DeviceStatePubSubType())
                                     : new RawType());
    ts.register_type(part);
    fdds::Topic* topic =
        part->create_topic(device_type ? kRawStateTopic : kRawTopic, ts.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
    fdds::SubscriberQos sq = fdds::SUBSCRIBER_QOS_DEFAULT;
    sq.partition().push_back(rehab::dds::partition::kAllDevices);
    fdds::Subscriber* sub = part->create_subscriber(sq);
    fdds::DataReader* reader = sub->create_datareader_with_profile(topic, "device_state");
    if (reader == nullptr) return 1;
    fdds::WaitSet ws;
    reader->get_statuscondition().set_enabled_statuses(fdds::StatusMask::data_available());
    ws.attach_condition(reader->get_statuscondition());
    RawSample s;
    rehab::msg::DeviceState m;
    rehab::msg::DeviceStatePubSubType type;
    void* const data = device_type ? static_cast<void*>(&m) : static_cast<void*>(&s);
    fdds::SampleInfo info;
    fdds::ConditionSeq active;
    while (more && std::chrono::steady_clock::now() < deadline) {
      ws.wait(active, eprosima::fastrtps::Duration_t(0, 100'000'000));
      const std::int64_t woke = rehab::mono_ns();
      while (reader->take_next_sample(data, &info) == RC::RETCODE_OK) {
        const std::int64_t now = rehab::mono_ns(), now_rt = realtime_ns();
        if (!info.valid_data || !more) continue;
        if (device_type) {
          const std::int64_t start = m.timestamp().mono_ns() + m.loop_period_error_ns();
          more = col.add(now, m.timestamp().mono_ns(), start, m.sequence_number(), type.getSerializedSizeProvider(&m)(),
                         stages_of(info, start, woke, now, now_rt));
        } else {
          more = col.add(now, s.tick_mono_ns, s.stamp_mono_ns, s.seq, 4 + s.size,
                         stages_of(info, s.stamp_mono_ns, woke, now, now_rt));
        }
      }
    }
    ws.detach_condition(reader->get_statuscondition());
    part->delete_contained_entities();
    factory->delete_participant(part);
  }
  Collected& c = col.result();
  std::FILE* f = std::fopen(out.c_str(), "w");
  if (f == nullptr) return 1;
  std::fprintf(f, "# gaps %llu udp %lld shm %d size %u lib %s\n", static_cast<unsigned long long>(c.gaps), c.udp,
               c.shm, c.size, mapped_fastrtps().c_str());
  for (std::size_t i = 0; i < c.from_tick.size(); ++i) {
    const Stages& st = c.stages[i];
    std::fprintf(f, "%lld %lld %lld %lld %lld %lld\n", static_cast<long long>(c.from_tick[i]),
                 static_cast<long long>(c.from_wake[i]), static_cast<long long>(st.to_source),
                 static_cast<long long>(st.source_to_rx), static_cast<long long>(st.rx_to_wake),
                 static_cast<long long>(st.wake_to_taken));
  }
  std::fclose(f);
  return c.from_tick.size() == samples ? 0 : 2;
}

// ---------------------------------------------------------------- publishers

int run_platform(const std::string& profile, double seconds, const std::string& out, int publisher_priority,
                 int publisher_spin_us, int publisher_lead_us) {
  rehab::device::ServiceOptions o;
  o.model = rehab::hardware::DeviceModel::kSpindle;
  o.id = kPlatformId;
  o.rate_hz = 1000.0;
  o.state_rate_hz = 1000.0;
  o.duration_s = seconds;
  o.dds_profile = profile;
  o.clinic_silence_s = 0.0;
  o.publisher_priority = publisher_priority;
  if (publisher_spin_us >= 0) o.publisher_spin_ns = static_cast<std::int64_t>(publisher_spin_us) * 1000;
  if (publisher_lead_us >= 0) o.publisher_lead_ns = static_cast<std::int64_t>(publisher_lead_us) * 1000;
  o.quiet = true;
  auto s = rehab::device::DeviceService::create(o);
  if (!s) {
    std::fprintf(stderr, "bench_dds_latency: %s\n", s.error().message.c_str());
    return 1;
  }
  if (auto r = (*s)->run(); !r) {
    std::fprintf(stderr, "bench_dds_latency: %s\n", r.error().message.c_str());
    return 1;
  }
  // Where the time goes before the DDS write (the service's own histograms,
  // 1 us bins): loop wake-up error, wake-up -> queued (the cycle's work),
  // queued -> publisher pass. The summary prints their medians over the runs.
  const auto lat = (*s)->state_latency();
  const auto wake = (*s)->loop_stats().wake_error;
  const auto us = [](const rehab::control::LatencyHistogram& h, double q) {
    return 1e-3 * static_cast<double>(q < 0 ? h.max_ns() : h.quantile_ns(q));
  };
  char line[384];
  std::snprintf(line, sizeof line,
                "wake %.0f %.0f build %.0f %.0f handoff %.0f %.0f %.0f convert %.0f %.0f write %.0f %.0f after %.0f %.0f",
                us(wake, 0.5), us(wake, 0.99), us(lat.build, 0.5), us(lat.build, 0.99), us(lat.handoff, 0.5),
                us(lat.handoff, 0.99), us(lat.handoff, -1), us(lat.convert, 0.5), us(lat.convert, 0.99),
                us(lat.write, 0.5), us(lat.write, 0.99), us(lat.after_write, 0.5), us(lat.after_write, 0.99));
  std::printf("platform stages (us, p50 p99 [max]): %s\n", line);
  if (std::FILE* f = out == "/dev/null" ? nullptr : std::fopen((out + ".stages").c_str(), "w")) {
    std::fprintf(f, "%s\n", line);
    std::fclose(f);
  }
  return 0;
}

int run_raw(const std::string& profile, double seconds, int priority, bool device_type) {
  auto* factory = fdds::DomainParticipantFactory::get_instance();
  if (factory->load_XML_profiles_file(rehab::dds::default_profiles_file()) != RC::RETCODE_OK) return 1;
  fdds::DomainParticipantQos pq;
  if (factory->get_participant_qos_from_profile(profile, pq) != RC::RETCODE_OK) {
    std::fprintf(stderr, "bench_dds_latency: no participant profile %s\n", profile.c_str());
    return 1;
  }
  pq.name("bench-lat-raw");
  fdds::DomainParticipant* part = factory->create_participant(0, pq);
  if (part == nullptr) return 1;
  fdds::TypeSupport ts(device_type ? static_cast<fdds::TopicDataType*>(new rehab::msg::DeviceStatePubSubType())
                                   : new RawType());
  ts.register_type(part);
  fdds::Topic* topic =
      part->create_topic(device_type ? kRawStateTopic : kRawTopic, ts.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  // The device's placement: its own partition, the device_state writer profile.
  fdds::PublisherQos pubq = fdds::PUBLISHER_QOS_DEFAULT;
  pubq.partition().push_back(rehab::dds::partition::device(kRawId).c_str());
  fdds::Publisher* pub = part->create_publisher(pubq);
  fdds::DataWriter* w = pub->create_datawriter_with_profile(topic, "device_state");
  if (w == nullptr) return 1;
  if (priority > 0) {
    // As the device's publisher thread (ServiceOptions::publisher_priority),
    // and only this thread: the entities above were created at normal
    // priority, as DeviceService creates the device's, so Fast DDS's own
    // threads of this participant (event, receive) run at normal priority
    // too. (Raised before the participant, they all ran at SCHED_FIFO, unlike
    // the platform's.)
    sched_param sp{};
    sp.sched_priority = priority;
    if (pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp) != 0) std::fprintf(stderr, "raw: SCHED_FIFO refused\n");
  }
  rehab::control::LatencyHistogram write_ns;
  RawSample s;
  s.size = device_state_size() - 4;
  rehab::msg::DeviceState m;
  m.device_id(kRawId);
  timespec next{};
  clock_gettime(CLOCK_MONOTONIC, &next);
  const std::int64_t end = rehab::mono_ns() + static_cast<std::int64_t>(seconds * 1e9);
  while (rehab::mono_ns() < end) {
    next.tv_nsec += 1'000'000;
    if (next.tv_nsec >= 1'000'000'000) {
      next.tv_nsec -= 1'000'000'000;
      ++next.tv_sec;
    }
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, nullptr);
    ++s.seq;
    s.tick_mono_ns = static_cast<std::int64_t>(next.tv_sec) * 1'000'000'000 + next.tv_nsec;
    s.stamp_mono_ns = rehab::mono_ns();
    if (device_type) {
      // The platform's encoding: the tick, and the start as its offset.
      m.sequence_number(s.seq);
      m.timestamp().mono_ns(s.tick_mono_ns);
      m.loop_period_error_ns(static_cast<std::int32_t>(s.stamp_mono_ns - s.tick_mono_ns));
      (void)w->write(&m);
    } else {
      (void)w->write(&s);
    }
    write_ns.add(rehab::mono_ns() - s.stamp_mono_ns);
  }
  // The writer's own time in write() (key, serialization, the synchronous
  // send), as the platform's stage line reports it.
  std::printf("raw stages (us, p50 p99): write %.0f %.0f\n", 1e-3 * static_cast<double>(write_ns.quantile_ns(0.5)),
              1e-3 * static_cast<double>(write_ns.quantile_ns(0.99)));
  part->delete_contained_entities();
  factory->delete_participant(part);
  return 0;
}

// ---------------------------------------------------------------- summary

double quantile(std::vector<std::int64_t>& v, double q) {
  if (v.empty()) return 0.0;
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return static_cast<double>(v[k]) * 1e-3;
}

struct Stats {
  double p50 = 0, p99 = 0, max = 0;
  std::size_t n = 0;
};

Stats stats(std::vector<std::int64_t> v) {
  Stats s;
  s.n = v.size();
  if (v.empty()) return s;
  s.max = static_cast<double>(*std::max_element(v.begin(), v.end())) * 1e-3;
  s.p99 = quantile(v, 0.99);
  s.p50 = quantile(v, 0.50);
  return s;
}

// Run files are named <lib>_<transport>_<side>_<rep>.txt by the script.
int summarize(const std::vector<std::string>& files) {
  struct Group {
    std::vector<std::int64_t> tick, wake;
    std::vector<double> run_p50, run_p99;
    unsigned long long gaps = 0;
    long long udp = 0;
    int shm_max = 0;
    std::size_t runs = 0;
    std::uint32_t size = 0;
    std::string lib;
    std::vector<std::vector<double>> stages;  // platform: wake p50 p99, build p50 p99, handoff p50 p99 max
    std::vector<std::int64_t> dds[4];         // Stages, pooled
    std::vector<double> dds_run_p50[4];       // each run's p50 of each
  };
  std::map<std::string, Group> g;  // "<lib>_<transport>_<side>"
  std::vector<std::string> libs, transports;
  for (const auto& path : files) {
    std::string base = path.substr(path.find_last_of('/') + 1);
    base = base.substr(0, base.rfind('_'));
    const auto a = base.find('_'), b = base.find('_', a + 1);
    if (a == std::string::npos || b == std::string::npos) continue;
    const std::string lib = base.substr(0, a), tr = base.substr(a + 1, b - a - 1);
    if (std::find(libs.begin(), libs.end(), lib) == libs.end()) libs.push_back(lib);
    if (std::find(transports.begin(), transports.end(), tr) == transports.end()) transports.push_back(tr);
    Group& gr = g[base];
    std::ifstream f(path);
    std::string line;
    std::getline(f, line);
    unsigned long long gaps = 0;
    long long udp = 0;
    int shm = 0;
    unsigned size = 0;
    char libpath[512] = {0};
    if (std::sscanf(line.c_str(), "# gaps %llu udp %lld shm %d size %u lib %511s", &gaps, &udp, &shm, &size, libpath) < 4)
      continue;
    std::vector<std::int64_t> tick, wake, dds[4];
    while (std::getline(f, line)) {
      long long t = 0, w = 0, d[4] = {0, 0, 0, 0};
      const int n = std::sscanf(line.c_str(), "%lld %lld %lld %lld %lld %lld", &t, &w, &d[0], &d[1], &d[2], &d[3]);
      if (n < 2) continue;
      tick.push_back(t);
      wake.push_back(w);
      if (n == 6)
        for (int k = 0; k < 4; ++k) dds[k].push_back(d[k]);
    }
    for (int k = 0; k < 4; ++k)
      if (!dds[k].empty()) {
        gr.dds_run_p50[k].push_back(stats(dds[k]).p50);
        gr.dds[k].insert(gr.dds[k].end(), dds[k].begin(), dds[k].end());
      }
    const Stats rs = stats(wake);
    gr.run_p50.push_back(rs.p50);
    gr.run_p99.push_back(rs.p99);
    gr.tick.insert(gr.tick.end(), tick.begin(), tick.end());
    gr.wake.insert(gr.wake.end(), wake.begin(), wake.end());
    gr.gaps += gaps;
    gr.udp += udp;
    gr.shm_max = std::max(gr.shm_max, shm);
    gr.size = size;
    gr.lib = libpath;
    ++gr.runs;
    std::ifstream st(path + ".stages");
    std::vector<double> v(13, 0.0);
    if (st && std::getline(st, line) &&
        std::sscanf(line.c_str(), "wake %lf %lf build %lf %lf handoff %lf %lf %lf", &v[0], &v[1], &v[2], &v[3], &v[4],
                    &v[5], &v[6]) == 7) {
      if (const auto at = line.find("convert"); at != std::string::npos)
        (void)std::sscanf(line.c_str() + at, "convert %lf %lf write %lf %lf after %lf %lf", &v[7], &v[8], &v[9],
                          &v[10], &v[11], &v[12]);
      gr.stages.push_back(v);
    }
  }
  std::printf("\nsamples pooled over the runs of each row; latency in us (p50 / p99 / max)\n");
  std::printf("from the start of the sample: platform, the control loop's actual wake-up (tick + wake-up error);\n"
              "raw, just before write(). In brackets from the writer loop's scheduled tick (both sides: a sample\n"
              "ages while its writer thread is stopped; the start stamp of raw does not see that)\n\n");
  std::printf("%-10s %-10s %-9s %5s %7s %24s %24s %6s %8s %4s %s\n", "library", "transport", "side", "runs", "samples",
              "p50 / p99 / max", "[tick p50 / p99]", "gaps", "udp/smp", "shm", "bytes");
  for (const auto& lib : libs)
    for (const auto& tr : transports)
      for (const char* side : {"platform", "raw", "raw-state"}) {
        auto it = g.find(lib + "_" + tr + "_" + side);
        if (it == g.end()) continue;
        Group& gr = it->second;
        const Stats w = stats(gr.wake), t = stats(gr.tick);
        char a[64], b[64];
        std::snprintf(a, sizeof a, "%.0f / %.0f / %.0f", w.p50, w.p99, w.max);
        std::snprintf(b, sizeof b, "[%.0f / %.0f]", t.p50, t.p99);
        std::printf("%-10s %-10s %-9s %5zu %7zu %24s %24s %6llu %8.3f %4d %u\n", lib.c_str(), tr.c_str(), side, gr.runs,
                    w.n, a, b, gr.gaps,
                    w.n ? static_cast<double>(gr.udp) / static_cast<double>(w.n) : 0.0, gr.shm_max, gr.size);
      }
  std::printf("\nlibraries mapped:\n");
  for (const auto& lib : libs)
    for (const auto& [k, gr] : g)
      if (k.rfind(lib + "_", 0) == 0) {
        std::printf("  %-10s %s\n", lib.c_str(), gr.lib.c_str());
        break;
      }
  std::printf("\nplatform / raw (p50, p99; 1.2 is the target), each run's p50 (from the start) in parentheses:\n");
  for (const auto& lib : libs)
    for (const auto& tr : transports) {
      auto p = g.find(lib + "_" + tr + "_platform"), r = g.find(lib + "_" + tr + "_raw");
      if (p == g.end() || r == g.end()) continue;
      const Stats ps = stats(p->second.wake), rs = stats(r->second.wake);
      const Stats pt = stats(p->second.tick), rt = stats(r->second.tick);
      std::printf("  %-10s %-10s p50 %.2f  p99 %.2f   [from the tick: p50 %.2f  p99 %.2f]   (", lib.c_str(), tr.c_str(),
                  ps.p50 / rs.p50, ps.p99 / rs.p99, pt.p50 / rt.p50, pt.p99 / rt.p99);
      for (double x : p->second.run_p50) std::printf(" %.0f", x);
      std::printf(" vs");
      for (double x : r->second.run_p50) std::printf(" %.0f", x);
      // The median run is less at the mercy of one run under a load burst than the pooled samples.
      auto median = [](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
      };
      std::printf(" )  median run: p50 %.2f  p99 %.2f\n", median(p->second.run_p50) / median(r->second.run_p50),
                  median(p->second.run_p99) / median(r->second.run_p99));
    }
  for (const auto& lib : libs)
    for (const auto& tr : transports) {
      auto p = g.find(lib + "_" + tr + "_raw-state"), r = g.find(lib + "_" + tr + "_raw");
      if (p == g.end() || r == g.end()) continue;
      const Stats ps = stats(p->second.wake), rs = stats(r->second.wake);
      std::printf("  %-10s %-10s raw-state / raw (the device's keyed type, no platform): p50 %.2f  p99 %.2f\n", lib.c_str(),
                  tr.c_str(), ps.p50 / rs.p50, ps.p99 / rs.p99);
    }
  std::printf("\nplatform, before the write (median over the runs of each run's p50 / p99, us): loop wake-up error;"
              "\nwake-up -> queued (the control cycle's own work); queued -> publisher thread's pass (its wake-up)\n");
  for (const auto& lib : libs)
    for (const auto& tr : transports) {
      auto p = g.find(lib + "_" + tr + "_platform");
      if (p == g.end() || p->second.stages.empty()) continue;
      auto med = [&](std::size_t k) {
        std::vector<double> x;
        for (const auto& v : p->second.stages) x.push_back(v[k]);
        std::sort(x.begin(), x.end());
        return x[x.size() / 2];
      };
      std::printf("  %-10s %-10s wake-up error %.0f / %.0f   cycle to queued %.0f / %.0f   queued to pass %.0f / %.0f\n",
                  lib.c_str(), tr.c_str(), med(0), med(1), med(2), med(3), med(4), med(5));
      std::printf("  %-10s %-10s conversion %.0f / %.0f   write() %.0f / %.0f   rest of the pass after it %.0f / %.0f\n",
                  "", "", med(7), med(8), med(9), med(10), med(11), med(12));
    }
  std::printf("\nafter the start, from Fast DDS's stamps (SampleInfo source_timestamp: the change entered the writer's"
              "\nhistory; reception_timestamp: the reader's); us, p50 pooled [median of the runs' p50] / p99 pooled:"
              "\n  start->writer history (platform: the cycle, the hand-off, conversion; both: key, serialization)"
              "\n  ->reader history (send, receive thread, key, insert)  ->wait() returned  ->taken (deserialized)\n");
  for (const auto& lib : libs)
    for (const auto& tr : transports)
      for (const char* side : {"platform", "raw", "raw-state"}) {
        auto it = g.find(lib + "_" + tr + "_" + side);
        if (it == g.end() || it->second.dds[0].empty()) continue;
        Group& gr = it->second;
        std::printf("  %-10s %-10s %-9s", lib.c_str(), tr.c_str(), side);
        for (int k = 0; k < 4; ++k) {
          std::vector<double> r = gr.dds_run_p50[k];
          std::sort(r.begin(), r.end());
          const Stats st = stats(gr.dds[k]);
          std::printf("  %6.1f [%5.1f] / %5.0f", st.p50, r[r.size() / 2], st.p99);
        }
        std::printf("\n");
      }
  if (libs.size() >= 2) {
    std::printf("\n%s / %s (p50, p99):\n", libs[0].c_str(), libs[1].c_str());
    for (const auto& tr : transports)
      for (const char* side : {"platform", "raw"}) {
        auto a = g.find(libs[0] + "_" + tr + "_" + side), b = g.find(libs[1] + "_" + tr + "_" + side);
        if (a == g.end() || b == g.end()) continue;
        const Stats as = stats(a->second.wake), bs = stats(b->second.wake);
        std::printf("  %-10s %-9s p50 %.2f  p99 %.2f\n", tr.c_str(), side, as.p50 / bs.p50, as.p99 / bs.p99);
      }
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string role = "main", side = "platform", profile = "rehab_local", out = "/dev/null", extra;
  std::size_t samples = 10000;
  int publisher_priority = -1, publisher_spin_us = -1, publisher_lead_us = -1;  // -1: the device's defaults
  int raw_priority = 0;                                 // the raw writer's SCHED_FIFO priority (0: normal)
  int subscriber_priority = 0;                          // the subscriber process's SCHED_FIFO priority (0: normal)
  double warmup_s = 2.0, timeout_s = 60.0;
  std::vector<std::string> files;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const char* v = i + 1 < argc ? argv[i + 1] : "";
    if (a == "--summarize") {
      for (++i; i < argc; ++i) files.emplace_back(argv[i]);
      return summarize(files);
    }
    if (a == "--role") role = v;
    else if (a == "--side") side = v;
    else if (a == "--profile") profile = v;
    else if (a == "--profiles-extra") extra = v;
    else if (a == "--samples") samples = static_cast<std::size_t>(std::atoll(v));
    else if (a == "--warmup-s") warmup_s = std::atof(v);
    else if (a == "--timeout-s") timeout_s = std::atof(v);
    else if (a == "--out") out = v;
    else if (a == "--publisher-priority") publisher_priority = std::atoi(v);
    else if (a == "--publisher-spin-us") publisher_spin_us = std::atoi(v);
    else if (a == "--publisher-lead-us") publisher_lead_us = std::atoi(v);
    else if (a == "--raw-priority") raw_priority = std::atoi(v);
    else if (a == "--subscriber-priority") subscriber_priority = std::atoi(v);
    else {
      std::fprintf(stderr, "bench_dds_latency: unknown option %s\n", a.c_str());
      return 64;
    }
    ++i;
  }
  if (side != "platform" && side != "raw" && side != "raw-state") {
    std::fprintf(stderr, "bench_dds_latency: --side platform|raw|raw-state\n");
    return 64;
  }
  // The benchmark's transport profiles (one transport each) beside rehab_profiles.xml.
  if (!extra.empty() &&
      fdds::DomainParticipantFactory::get_instance()->load_XML_profiles_file(extra) != RC::RETCODE_OK) {
    std::fprintf(stderr, "bench_dds_latency: cannot load %s\n", extra.c_str());
    return 1;
  }
  if (role == "subscriber") return subscriber(side, profile, samples, warmup_s, timeout_s, out, subscriber_priority);

  // Publisher: long enough for discovery, the warm-up and the samples; the
  // subscriber process ends once it has them.
  const double seconds = 3.0 + warmup_s + static_cast<double>(samples) / 1000.0 + 1.0;
  const std::string n = std::to_string(samples), w = std::to_string(warmup_s), t = std::to_string(seconds + 10.0),
                    sp = std::to_string(subscriber_priority);
  const pid_t pid = fork();
  if (pid == 0) {
    std::vector<const char*> args = {argv[0], "--role", "subscriber", "--side", side.c_str(), "--profile",
                                     profile.c_str(), "--samples", n.c_str(), "--warmup-s", w.c_str(),
                                     "--timeout-s", t.c_str(), "--out", out.c_str(), "--subscriber-priority",
                                     sp.c_str()};
    if (!extra.empty()) {
      args.push_back("--profiles-extra");
      args.push_back(extra.c_str());
    }
    args.push_back(nullptr);
    execv("/proc/self/exe", const_cast<char* const*>(args.data()));
    _exit(127);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const int rc = side == "platform" ? run_platform(profile, seconds, out, publisher_priority, publisher_spin_us, publisher_lead_us) : run_raw(profile, seconds, raw_priority, side == "raw-state");
  int status = 0;
  waitpid(pid, &status, 0);
  const int sub_rc = WIFEXITED(status) ? WEXITSTATUS(status) : 128;
  std::printf("RESULT side=%s profile=%s publisher_rc=%d subscriber_rc=%d serialized_bytes=%u lib=%s\n", side.c_str(),
              profile.c_str(), rc, sub_rc, device_state_size(), mapped_fastrtps().c_str());
  return rc != 0 ? rc : sub_rc;
}
