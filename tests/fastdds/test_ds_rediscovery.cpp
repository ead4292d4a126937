// Rediscovery through a restarted Discovery Server (the open WAN,
// docs/deployment.md section 3; patch 0007 of deploy/fastdds).
//
// The Discovery Server (tests/fastdds/ds_server.cpp: a SERVER participant
// from deploy/dds/discovery_server.xml.in, on the library under test) runs
// as a child process on 127.0.0.1; two clients of this process use the
// rehab_wan profile of deploy/dds/rehab_profiles.xml, each with a writer:
// "clinic", listening on TCP, and "home", a TCP client without a listening
// port that also names the clinic as a peer (as rehab-device does). The
// server is killed with SIGKILL, left down as test_deploy_discovery_server
// leaves it (2.3 s: less than its 4 s lease, so the clients may not drop it)
// and started again, kRestarts times. After each start, once the server
// listens, a new client (tests/fastdds/ds_client.cpp, a process of its own,
// TCP without a listening port, reading both writers' topics) joins. The
// test asserts, for every restart, that within kBound of the start the
// server discovered both clients again (its discovery callback, printed by
// the child) and the new client discovered both through it (DS v2 relays a
// participant only to clients it shares a topic with, so this needs the
// clients' endpoints at the server). Each restart's times are printed.
// Unpatched, the server gets the clients' endpoints later after every
// restart it comes back from within its lease, and the new client with it.
//
// REHAB_DS_RESTARTS, REHAB_DS_DOWN_MS and REHAB_DS_WAIT_S change the counts
// (to measure); REHAB_DS_TRACE=1 prints the children's discovery lines;
// REHAB_FDDS_LOG=1 prints Fast DDS's warnings (all processes).
// Inside deploy/netns-exec (ctest labels dds;heavy, about 55 s).
#include <gtest/gtest.h>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/attributes/ServerAttributes.h>
#include <fastdds/rtps/transport/TCPv4TransportDescriptor.h>
#include <fastrtps/types/TypesBase.h>
#include <fastrtps/utils/IPLocator.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "rehab/msg/devicePubSubTypes.h"

#ifndef REHAB_DS_SERVER
#error "REHAB_DS_SERVER (the fastdds_ds_server binary) must be defined"
#endif
#ifndef REHAB_DS_CLIENT
#error "REHAB_DS_CLIENT (the fastdds_ds_client binary) must be defined"
#endif
#ifndef REHAB_SOURCE_DIR_DEFAULT
#error "REHAB_SOURCE_DIR_DEFAULT must be defined"
#endif

namespace fdds = eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::IPLocator;
using eprosima::fastrtps::rtps::Locator_t;
using eprosima::fastrtps::rtps::ParticipantDiscoveryInfo;
using eprosima::fastrtps::types::ReturnCode_t;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

namespace {

int env_int(const char* name, int fallback) {
  const char* v = std::getenv(name);
  return (v != nullptr && std::atoi(v) > 0) ? std::atoi(v) : fallback;
}

const int kRestarts = env_int("REHAB_DS_RESTARTS", 12);
const int kDownMs = env_int("REHAB_DS_DOWN_MS", 2300);
const int kWaitS = env_int("REHAB_DS_WAIT_S", 30);
constexpr auto kBound = 5s;
constexpr uint16_t kServerPort = 17811;
constexpr uint16_t kClinicPort = 17812;
const char* const kServerPrefix = "44.53.00.5f.45.50.52.4f.53.49.4d.41";

long long ms_of(Clock::time_point t) {
  return std::chrono::duration_cast<std::chrono::milliseconds>(t.time_since_epoch()).count();
}

std::string source_dir() {
  const char* v = std::getenv("REHAB_SOURCE_DIR");
  return v != nullptr ? v : REHAB_SOURCE_DIR_DEFAULT;
}

std::string replace_all(std::string s, const std::string& from, const std::string& to) {
  for (std::size_t at = s.find(from); at != std::string::npos; at = s.find(from, at + to.size()))
    s.replace(at, from.size(), to);
  return s;
}

// A child process (the server, or a new client) and its discovery lines, by participant name.
class ChildProcess {
 public:
  ~ChildProcess() { kill(); }

  bool start(std::vector<std::string> args) {
    kill();
    int fds[2];
    if (pipe2(fds, O_CLOEXEC) != 0) return false;
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      discovered_.clear();
      ready_ms_ = 0;
    }
    pid_name_ = args.size() > 3 ? args[3] : "server";
    pid_ = fork();
    if (pid_ == 0) {
      dup2(fds[1], STDOUT_FILENO);
      // Not this process's sockets (asio does not mark them close-on-exec): a child holding a
      // copy of a TCP connection would keep it open after this process closed it.
      close_range(3, ~0U, 0);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(fds[1]);
    if (pid_ < 0) {
      close(fds[0]);
      return false;
    }
    reader_ = std::thread([this, fd = fds[0]] { read_lines(fd); });
    return true;
  }

  void kill() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGKILL);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    if (reader_.joinable()) reader_.join();
  }

  // ms (monotonic) at which the child first discovered NAME, if before DEADLINE.
  std::optional<long long> wait_discovered(const std::string& name, Clock::time_point deadline) {
    std::unique_lock<std::mutex> lock(mutex_);
    cv_.wait_until(lock, deadline, [&] { return discovered_.count(name) != 0; });
    if (const auto it = discovered_.find(name); it != discovered_.end()) return it->second;
    return std::nullopt;
  }
  long long ready_ms() {
    std::lock_guard<std::mutex> lock(mutex_);
    return ready_ms_;
  }
  bool wait_ready(Clock::time_point deadline) {
    std::unique_lock<std::mutex> lock(mutex_);
    return cv_.wait_until(lock, deadline, [&] { return ready_ms_ != 0; });
  }

 private:
  void read_lines(int fd) {
    std::string buffer;
    char chunk[512];
    for (;;) {
      const ssize_t n = read(fd, chunk, sizeof chunk);
      if (n <= 0) break;
      buffer.append(chunk, static_cast<std::size_t>(n));
      for (std::size_t eol; (eol = buffer.find('\n')) != std::string::npos;) {
        std::istringstream line(buffer.substr(0, eol));
        buffer.erase(0, eol + 1);
        long long ms = 0;
        std::string what, name;
        line >> ms >> what >> name;
        if (std::getenv("REHAB_DS_TRACE") != nullptr)
          std::printf("%lld %s: %s %s\n", ms, pid_name_.c_str(), what.c_str(), name.c_str());
        std::lock_guard<std::mutex> lock(mutex_);
        if (what == "ready") ready_ms_ = ms;
        if (what == "discovered") discovered_.emplace(name, ms);
        cv_.notify_all();
      }
    }
    close(fd);
  }

  pid_t pid_ = -1;
  std::string pid_name_;
  std::thread reader_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::map<std::string, long long> discovered_;
  long long ready_ms_ = 0;
};

// A client's view of the server: the times of its discovery and drop events.
class ServerEvents : public fdds::DomainParticipantListener {
 public:
  void on_participant_discovery(fdds::DomainParticipant*, ParticipantDiscoveryInfo&& info) override {
    if (info.info.m_participantName.to_string() != "rehab-discovery-server") return;
    std::lock_guard<std::mutex> lock(mutex);
    events.emplace_back(ms_of(Clock::now()), info.status);
  }
  std::string since(long long t0) {
    std::lock_guard<std::mutex> lock(mutex);
    std::string out;
    for (const auto& [ms, status] : events) {
      if (ms < t0) continue;
      const char* what = status == ParticipantDiscoveryInfo::DISCOVERED_PARTICIPANT ? "discovered"
                         : status == ParticipantDiscoveryInfo::DROPPED_PARTICIPANT  ? "dropped"
                         : status == ParticipantDiscoveryInfo::REMOVED_PARTICIPANT  ? "removed"
                                                                                    : "changed";
      out += " " + std::string(what) + "@" + std::to_string(ms - t0);
    }
    return out.empty() ? " -" : out;
  }

 private:
  std::mutex mutex;
  std::vector<std::pair<long long, ParticipantDiscoveryInfo::DISCOVERY_STATUS>> events;
};

// A writer or a reader of TOPIC in P: a server (DS v2) relays a participant's
// discovery data only to the clients it shares a topic with.
bool add_endpoint(fdds::DomainParticipant* p, const std::string& topic, bool writer) {
  fdds::TypeSupport type(new rehab::msg::HeartbeatPubSubType());
  if (type.register_type(p) != ReturnCode_t::RETCODE_OK) return false;
  fdds::Topic* t = p->create_topic(topic, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  if (t == nullptr) return false;
  if (writer) {
    fdds::Publisher* pub = p->create_publisher(fdds::PUBLISHER_QOS_DEFAULT);
    return pub != nullptr && pub->create_datawriter(t, fdds::DATAWRITER_QOS_DEFAULT) != nullptr;
  }
  fdds::Subscriber* sub = p->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
  return sub != nullptr && sub->create_datareader(t, fdds::DATAREADER_QOS_DEFAULT) != nullptr;
}

Locator_t tcp_locator(uint16_t port, bool logical) {
  Locator_t loc;
  loc.kind = LOCATOR_KIND_TCPv4;
  IPLocator::setIPv4(loc, "127.0.0.1");
  IPLocator::setPhysicalPort(loc, port);
  if (logical) IPLocator::setLogicalPort(loc, port);
  return loc;
}

// The rehab_wan profile as rehab::dds applies it (device/dds/dds.cpp): the
// server as REHAB_DISCOVERY_SERVER names it, a listening port as
// REHAB_DDS_TCP_PORT, a peer as REHAB_DDS_PEERS.
std::optional<fdds::DomainParticipantQos> wan_qos(const std::string& name, uint16_t listening_port,
                                                  uint16_t peer_port) {
  fdds::DomainParticipantQos q;
  if (fdds::DomainParticipantFactory::get_instance()->get_participant_qos_from_profile("rehab_wan", q) !=
      ReturnCode_t::RETCODE_OK)
    return std::nullopt;
  q.name(name);
  eprosima::fastdds::rtps::RemoteServerAttributes server;
  if (!server.ReadguidPrefix(kServerPrefix)) return std::nullopt;
  server.metatrafficUnicastLocatorList.push_back(tcp_locator(kServerPort, true));
  q.wire_protocol().builtin.discovery_config.m_DiscoveryServers = {server};
  for (auto& t : q.transport().user_transports) {
    auto tcp = std::dynamic_pointer_cast<eprosima::fastdds::rtps::TCPv4TransportDescriptor>(t);
    if (!tcp) continue;
    auto copy = std::make_shared<eprosima::fastdds::rtps::TCPv4TransportDescriptor>(*tcp);
    if (listening_port != 0) copy->listening_ports = {listening_port};
    t = copy;
  }
  if (peer_port != 0) q.wire_protocol().builtin.initialPeersList.push_back(tcp_locator(peer_port, false));
  return q;
}

// The server child and the two clients, both discovered by the server.
class DiscoveryServer : public ::testing::Test {
 protected:
  void SetUp() override {
    if (const char* v = std::getenv("REHAB_FDDS_LOG"); v != nullptr && *v == '1')
      fdds::Log::SetVerbosity(fdds::Log::Warning);
    const std::string src = source_dir();
    factory = fdds::DomainParticipantFactory::get_instance();
    ASSERT_EQ(factory->load_XML_profiles_file(src + "/deploy/dds/rehab_profiles.xml"), ReturnCode_t::RETCODE_OK);

    // The server's configuration is the deployment's template, rendered as rehab-discovery-server does.
    std::ifstream in(src + "/deploy/dds/discovery_server.xml.in");
    ASSERT_TRUE(in) << "cannot read " << src << "/deploy/dds/discovery_server.xml.in";
    std::stringstream text;
    text << in.rdbuf();
    std::string xml_text = replace_all(text.str(), "@ADDRESS@", "127.0.0.1");
    xml_text = replace_all(xml_text, "@PORT@", std::to_string(kServerPort));
    xml_text = replace_all(xml_text, "@PREFIX@", kServerPrefix);
    xml_text = replace_all(xml_text, "@WAN@", "0.0.0.0");
    ASSERT_NE(mkdtemp(dir.data()), nullptr);
    xml = std::string(dir.data()) + "/discovery_server.xml";
    std::ofstream(xml) << xml_text;

    ASSERT_TRUE(server.start(server_args()));
    const auto clinic_qos = wan_qos("clinic", kClinicPort, 0);
    const auto home_qos = wan_qos("home", 0, kClinicPort);
    ASSERT_TRUE(clinic_qos && home_qos) << "profile rehab_wan not found";
    // Every client is discovered at start-up (one whose bind response was ignored never was:
    // patch 0009).
    auto make = [&](fdds::DomainParticipant*& p, const fdds::DomainParticipantQos& q,
                    fdds::DomainParticipantListener* events, const char* name, const char* topic) {
      p = factory->create_participant(0, q, events);
      if (p == nullptr || !add_endpoint(p, topic, true)) return false;
      return server.wait_discovered(name, Clock::now() + 20s).has_value();
    };
    ASSERT_TRUE(make(clinic, *clinic_qos, &clinic_events, "clinic", "rehab/test/ds_clinic"))
        << "the server never discovered the clinic client";
    ASSERT_TRUE(make(home, *home_qos, &home_events, "home", "rehab/test/ds_home"))
        << "the server never discovered the home client";
  }
  void TearDown() override {
    server.kill();
    for (auto* p : {home, clinic}) {
      if (p == nullptr) continue;
      p->delete_contained_entities();
      factory->delete_participant(p);
    }
    if (!xml.empty()) std::remove(xml.c_str());
    rmdir(dir.data());
  }

  std::vector<std::string> server_args() const { return {REHAB_DS_SERVER, xml, "rehab_discovery_server"}; }
  // A new TCP client without a listening port (a home joining, a process of its own) reading both
  // clients' topics.
  bool start_joiner(ChildProcess& joiner, const std::string& name) const {
    return joiner.start({REHAB_DS_CLIENT, source_dir() + "/deploy/dds/rehab_profiles.xml",
                         std::to_string(kServerPort), name, "rehab/test/ds_clinic", "rehab/test/ds_home"});
  }
  // ms from T0 until JOINER discovered both clients through the server (-1: not by DEADLINE).
  static long long found_both(ChildProcess& joiner, Clock::time_point t0, Clock::time_point deadline) {
    const auto c = joiner.wait_discovered("clinic", deadline);
    const auto h = joiner.wait_discovered("home", deadline);
    return (c && h) ? std::max(*c, *h) - ms_of(t0) : -1;
  }

  fdds::DomainParticipantFactory* factory = nullptr;
  std::string dir = "/tmp/rehab-ds-rediscovery.XXXXXX";
  std::string xml;
  ChildProcess server;
  ServerEvents clinic_events, home_events;
  fdds::DomainParticipant* clinic = nullptr;
  fdds::DomainParticipant* home = nullptr;
};

const long long kBoundMs = std::chrono::duration_cast<std::chrono::milliseconds>(kBound).count();
bool within(long long ms) { return ms >= 0 && ms < kBoundMs; }

TEST_F(DiscoveryServer, EveryRestartedServerRediscoversBothClientsWithinTheBound) {
  std::vector<long long> home_ms, clinic_ms, late_ms;
  for (int i = 1; i <= kRestarts; ++i) {
    server.kill();
    std::this_thread::sleep_for(std::chrono::milliseconds(kDownMs));
    const auto t0 = Clock::now();
    ASSERT_TRUE(server.start(server_args()));
    const auto deadline = t0 + std::chrono::seconds(kWaitS);
    // As test_deploy_discovery_server checks it: a participant that joins once the server listens
    // finds both existing ones through it.
    ChildProcess joiner;
    ASSERT_TRUE(server.wait_ready(deadline)) << "restart " << i << ": the server did not start";
    ASSERT_TRUE(start_joiner(joiner, "late-" + std::to_string(i)));
    const auto c = server.wait_discovered("clinic", deadline);
    const auto h = server.wait_discovered("home", deadline);
    const long long base = ms_of(t0);
    clinic_ms.push_back(c ? *c - base : -1);
    home_ms.push_back(h ? *h - base : -1);
    late_ms.push_back(found_both(joiner, t0, deadline));
    joiner.kill();
    std::printf("restart %2d: server up at %lld ms; it rediscovered clinic in %lld ms, home in %lld ms; "
                "a new client found both in %lld ms; home saw the server:%s; clinic:%s\n",
                i, server.ready_ms() > 0 ? server.ready_ms() - base : -1, clinic_ms.back(), home_ms.back(),
                late_ms.back(), home_events.since(base).c_str(), clinic_events.since(base).c_str());
    std::fflush(stdout);
  }
  for (int i = 0; i < kRestarts; ++i) {
    const auto k = static_cast<std::size_t>(i);
    EXPECT_TRUE(within(clinic_ms[k])) << "restart " << i + 1 << ": the clinic client (listening) rediscovered in "
                                      << clinic_ms[k] << " ms (-1: not within " << kWaitS << " s)";
    EXPECT_TRUE(within(home_ms[k])) << "restart " << i + 1
                                    << ": the home client (TCP, no listening port) rediscovered in " << home_ms[k]
                                    << " ms (-1: not within " << kWaitS << " s)";
    EXPECT_TRUE(within(late_ms[k])) << "restart " << i + 1 << ": a new client found both existing ones in "
                                    << late_ms[k] << " ms (-1: not within " << kWaitS << " s)";
  }
}

}  // namespace
