// rehab-dds-probe: one DDS participant made by rehab::dds with the
// deployment's options, publishing and/or subscribing platform topics, and
// reporting what it sees as timestamped lines on stdout. Used by the
// deployment tests (discovery server, restarts, network namespaces) and by
// operators to check a host's DDS set-up (docs/deployment.md):
//
//   rehab-dds-probe --profile rehab_wan_secure --security-dir /etc/rehablink/security/device
//       --pub rehab/device_state@device/dev-1 --sub rehab/prescription@device/dev-1 --until-matched --timeout 20
//
// Lines: "<unix ms> <event> <fields...>"; events: ready, matched, unmatched,
// first-sample, stats, all-matched, samples-reached, error, summary.
#include <CLI/CLI.hpp>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <functional>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "devicePubSubTypes.h"
#include "device_statusPubSubTypes.h"
#include "prescriptionPubSubTypes.h"
#include "device/dds/dds.hpp"

#include <fastdds/dds/log/Log.hpp>

namespace {

using namespace rehab::dds;
using namespace std::chrono_literals;

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }

long long now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

void emit(const std::string& line) {
  std::printf("%lld %s\n", now_ms(), line.c_str());
  std::fflush(stdout);
}

struct Endpoint {
  std::string kind;   // pub or sub
  std::string topic;
  std::string where;  // partitions as given
  std::function<int()> matched;
  std::function<void(unsigned long long)> write;  // pub
  std::function<std::size_t()> take;              // sub: new samples
  int last_matched = 0;
  unsigned long long samples = 0;
  bool got_first = false;
};

// Sample content per topic type: the device id as key, a sequence number
// and the marker text in a string field.
void fill(rehab::msg::DeviceState& s, const std::string& id, const std::string&, unsigned long long n) {
  s.device_id(id);
  s.sequence_number(n);
}
void fill(rehab::msg::DeviceStatus& s, const std::string& id, const std::string&, unsigned long long n) {
  s.device_id(id);
  s.status_sequence(n);
}
void fill(rehab::msg::Prescription& s, const std::string& id, const std::string& marker, unsigned long long n) {
  s.device_id(id);
  s.prescription_id("rx-probe");
  s.version(static_cast<uint32_t>(n));
  s.notes(marker);
}
void fill(rehab::msg::Heartbeat& s, const std::string& id, const std::string& marker, unsigned long long n) {
  s.participant_id(id);
  s.role(marker.substr(0, 32));
  s.heartbeat_sequence(n);
}
void fill(rehab::msg::ExerciseCommand& s, const std::string& id, const std::string& marker, unsigned long long n) {
  s.device_id(id);
  s.command_sequence(n);
  s.kind(rehab::msg::COMMAND_HEARTBEAT);
  s.issuer(marker.substr(0, 32));
}
std::string key_of(const rehab::msg::DeviceState& s) { return s.device_id().to_string(); }
std::string key_of(const rehab::msg::DeviceStatus& s) { return s.device_id().to_string(); }
std::string key_of(const rehab::msg::Prescription& s) { return s.device_id().to_string(); }
std::string key_of(const rehab::msg::Heartbeat& s) { return s.participant_id().to_string(); }
std::string key_of(const rehab::msg::ExerciseCommand& s) { return s.device_id().to_string(); }

template <class PubSub>
rehab::Result<Endpoint> make_endpoint(Participant& p, const std::string& kind, const std::string& topic,
                                      const std::vector<std::string>& partitions, const std::string& where,
                                      const std::string& id, const std::string& marker, bool print_keys) {
  Endpoint e;
  e.kind = kind;
  e.topic = topic;
  e.where = where;
  const std::string profile = topic.substr(topic.find('/') + 1);
  if (kind == "pub") {
    auto w = p.writer<PubSub>(topic, profile, EndpointOptions{.partitions = partitions});
    if (!w) return tl::unexpected(w.error());
    std::shared_ptr<Writer<PubSub>> sw(std::move(*w));
    e.matched = [sw] { return sw->matched(); };
    e.write = [sw, id, marker](unsigned long long n) {
      typename PubSub::type s;
      fill(s, id, marker, n);
      sw->write(s);
    };
  } else {
    auto r = p.reader<PubSub>(topic, profile, EndpointOptions{.partitions = partitions});
    if (!r) return tl::unexpected(r.error());
    std::shared_ptr<Reader<PubSub>> sr(std::move(*r));
    e.matched = [sr] { return sr->matched(); };
    e.take = [sr, topic, print_keys] {
      return sr->take([&](const typename PubSub::type& s, const auto&) {
        if (print_keys) emit("sample " + topic + " key=" + key_of(s));
      });
    };
  }
  return e;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"rehab-dds-probe: publish/subscribe RehabLink topics with a deployment's DDS options"};
  auto env_opt = options_from_environment();
  if (!env_opt) {
    std::cerr << "rehab-dds-probe: " << env_opt.error().message << "\n";
    return 2;
  }
  ParticipantOptions opt = *env_opt;
  if (opt.name.empty()) opt.name = "rehab-dds-probe";
  std::vector<std::string> pubs, subs;
  std::string id = "dev-1", marker = "rehab-probe";
  double rate_hz = 20, duration_s = 0, timeout_s = 0;
  bool until_matched = false, print_keys = false;
  std::string fastdds_log = "error";
  int matched_at_least = 0;
  unsigned long long until_samples = 0;
  app.add_option("--profile", opt.profile, "participant profile")->capture_default_str();
  app.add_option("--profiles-file", opt.profiles_file, "XML profiles file");
  app.add_option("--domain", opt.domain_id, "DDS domain")->capture_default_str();
  app.add_option("--name", opt.name, "participant name")->capture_default_str();
  app.add_option("--security-dir", opt.security.directory, "rehab-pki bundle of this participant");
  app.add_flag("--require-security", opt.require_security, "refuse to run without DDS-Security");
  app.add_option("--discovery-server", opt.discovery_server, "[PREFIX@]HOST:PORT[;...]");
  app.add_option("--tcp-port", opt.tcp_listening_port, "TCP listening port (WAN, clinic side)");
  app.add_option("--peers", opt.peers, "unicast discovery peers HOST[:PORT][;...]");
  app.add_option("--pub", pubs, "TOPIC[@PARTITION[,PARTITION]]");
  app.add_option("--sub", subs, "TOPIC[@PARTITION[,PARTITION]]");
  app.add_option("--id", id, "device id written as the samples' key")->capture_default_str();
  app.add_option("--marker", marker, "text written into the samples")->capture_default_str();
  app.add_option("--rate", rate_hz, "publication rate, Hz")->check(CLI::Range(0.1, 1000.0))->capture_default_str();
  app.add_option("--duration", duration_s, "run time in s (0: until SIGTERM)");
  app.add_flag("--until-matched", until_matched, "exit 0 once every endpoint is matched");
  app.add_option("--until-samples", until_samples, "exit 0 once every reader has this many samples");
  app.add_option("--matched-at-least", matched_at_least,
                 "with --duration: run on until every endpoint matched this many (then 3 s more, for the samples "
                 "to reach the last), within --timeout");
  app.add_option("--timeout", timeout_s, "exit 1 when the --until condition is not met in time (s)");
  app.add_flag("--print-keys", print_keys, "print the key of every sample received");
  app.add_option("--fastdds-log", fastdds_log,
                 "Fast DDS log verbosity: error (the services' level), warning or info (a transport or discovery "
                 "diagnosis: e.g. TCP logical ports that never open are only warnings)")
      ->check(CLI::IsMember({"error", "warning", "info"}))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  std::signal(SIGTERM, on_signal);
  std::signal(SIGINT, on_signal);

  namespace fl = eprosima::fastdds::dds;
  fl::Log::SetVerbosity(fastdds_log == "info" ? fl::Log::Kind::Info
                        : fastdds_log == "warning" ? fl::Log::Kind::Warning
                                                   : fl::Log::Kind::Error);
  auto participant = Participant::create(opt);
  if (!participant) {
    emit("error " + participant.error().message);
    std::cerr << "rehab-dds-probe: " << participant.error().message << "\n";
    return 3;
  }
  std::vector<Endpoint> endpoints;
  auto add = [&](const std::string& kind, const std::string& spec) -> rehab::Status {
    std::string topic = spec, where;
    std::vector<std::string> partitions;
    if (auto at = spec.find('@'); at != std::string::npos) {
      topic = spec.substr(0, at);
      where = spec.substr(at + 1);
      std::stringstream ss(where);
      for (std::string part; std::getline(ss, part, ',');) partitions.push_back(part);
    }
    rehab::Result<Endpoint> e = rehab::error("unsupported topic " + topic);
    auto& p = **participant;
    if (topic == topic::kDeviceState)
      e = make_endpoint<rehab::msg::DeviceStatePubSubType>(p, kind, topic, partitions, where, id, marker, print_keys);
    else if (topic == topic::kDeviceStatus)
      e = make_endpoint<rehab::msg::DeviceStatusPubSubType>(p, kind, topic, partitions, where, id, marker, print_keys);
    else if (topic == topic::kPrescription)
      e = make_endpoint<rehab::msg::PrescriptionPubSubType>(p, kind, topic, partitions, where, id, marker, print_keys);
    else if (topic == topic::kHeartbeat)
      e = make_endpoint<rehab::msg::HeartbeatPubSubType>(p, kind, topic, partitions, where, id, marker, print_keys);
    else if (topic == topic::kCommand)
      e = make_endpoint<rehab::msg::ExerciseCommandPubSubType>(p, kind, topic, partitions, where, id, marker,
                                                               print_keys);
    if (!e) return tl::unexpected(e.error());
    endpoints.push_back(std::move(*e));
    return {};
  };
  for (const auto& s : pubs)
    if (auto ok = add("pub", s); !ok) {
      emit("error " + ok.error().message);
      return 4;
    }
  for (const auto& s : subs)
    if (auto ok = add("sub", s); !ok) {
      emit("error " + ok.error().message);
      return 4;
    }
  emit(std::string("ready profile=") + opt.profile + " secure=" + ((*participant)->secure() ? "1" : "0") +
       " endpoints=" + std::to_string(endpoints.size()));

  const auto start = std::chrono::steady_clock::now();
  const auto period = std::chrono::duration<double>(1.0 / rate_hz);
  auto next_write = start;
  auto next_stats = start + 1s;
  unsigned long long seq = 0;
  bool matched_reported = false, samples_reported = false;
  std::optional<std::chrono::steady_clock::time_point> enough_matched;  // --matched-at-least reached
  int rc = 0;
  while (!g_stop) {
    const auto now = std::chrono::steady_clock::now();
    const double elapsed = std::chrono::duration<double>(now - start).count();
    if (now >= next_write) {
      ++seq;
      for (auto& e : endpoints)
        if (e.write) e.write(seq);
      next_write += std::chrono::duration_cast<std::chrono::steady_clock::duration>(period);
    }
    bool all_matched = !endpoints.empty(), all_samples = until_samples > 0, enough = true;
    for (auto& e : endpoints) {
      const int m = e.matched();
      if (m != e.last_matched) {
        emit(std::string(m > e.last_matched ? "matched " : "unmatched ") + e.kind + " " + e.topic + " count=" +
             std::to_string(m));
        e.last_matched = m;
      }
      if (m == 0) all_matched = false;
      if (m < matched_at_least) enough = false;
      if (e.take) {
        const std::size_t n = e.take();
        e.samples += n;
        if (n > 0 && !e.got_first) {
          e.got_first = true;
          emit("first-sample " + e.topic);
        }
        if (e.samples < until_samples) all_samples = false;
      }
    }
    if (all_matched && !matched_reported) {
      emit("all-matched");
      matched_reported = true;
      if (until_matched) break;
    }
    if (all_samples && !samples_reported) {
      emit("samples-reached");
      samples_reported = true;
      if (until_samples > 0) break;
    }
    if (now >= next_stats) {
      std::string line = "stats";
      for (const auto& e : endpoints)
        line += " " + e.kind + ":" + e.topic + "=" + std::to_string(e.kind == "pub" ? seq : e.samples) + "/m" +
                std::to_string(e.last_matched);
      emit(line);
      next_stats += 1s;
    }
    if (enough && !enough_matched) enough_matched = now;
    if (timeout_s > 0 && elapsed > timeout_s && (until_matched || until_samples > 0 || matched_at_least > 0)) {
      emit("error timeout");
      rc = 1;
      break;
    }
    const bool lingered = matched_at_least <= 0 || (enough_matched && now - *enough_matched > 3s);
    if (duration_s > 0 && elapsed > duration_s && lingered) break;
    std::this_thread::sleep_for(2ms);
  }
  std::string line = "summary";
  for (const auto& e : endpoints)
    line += " " + e.kind + ":" + e.topic + "=" + std::to_string(e.kind == "pub" ? seq : e.samples) + "/m" +
            std::to_string(e.last_matched);
  emit(line);
  return rc;
}
