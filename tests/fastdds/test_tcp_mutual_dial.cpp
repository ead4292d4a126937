// Regression test of the Fast DDS 2.9.1 TCP mutual-dial defect
// (deploy/fastdds/patches/0005-tcp-mutual-dial-channel.patch).
//
// Listening TCPv4 participants that each name the others as initial peers dial
// each other at once: every pair has two connections, one each way. Unpatched,
// the link then loses the RTCP message framing ("Size of incoming TCP message
// is bigger than buffer capacity: 1346589764", the magic "RTCP" read as a
// length), its receive thread spins on the closed socket ("Bad RTCP body
// size: 0"), data stops, and deleting the participant may never return. Seen
// in test_deploy_secure_wan with mutual REHAB_DDS_PEERS lists.
//
// Each round forks kPeers processes (one listening participant each, TCP only,
// no UDP or shared memory), all started at once, each naming every other as an
// initial peer. Each writes a Heartbeat every 20 ms for 14 s and counts the
// others'.
// The test asserts, for every process of every round:
//   * it heard every other process, and still heard each of them in the last
//     seconds of the round (no link went deaf after the start); one pair in a
//     run that never heard each other at all is reported, not failed: the
//     open defect of deploy/fastdds/README.md, "0005: status" (about 1 round
//     in 40 with 0005); more than one fails,
//   * Fast DDS logged no framing error, no failed body read while running and at most a
//     few in all (deleting the participants closes links mid-read; a spinning thread logs
//     thousands a second),
//   * its participant was deleted within 10 s, and the process exited 0.
// Inside deploy/netns-exec (ctest label dds).
#include <gtest/gtest.h>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/transport/TCPv4TransportDescriptor.h>
#include <fastrtps/types/TypesBase.h>
#include <fastrtps/utils/IPLocator.h>

#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "rehab/msg/devicePubSubTypes.h"

namespace fdds = eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::IPLocator;
using eprosima::fastrtps::rtps::Locator_t;
using eprosima::fastrtps::types::ReturnCode_t;
using Clock = std::chrono::steady_clock;

namespace {

int env_int(const char* name, int fallback) {
  const char* v = std::getenv(name);
  return (v != nullptr && std::atoi(v) > 0) ? std::atoi(v) : fallback;
}

// REHAB_FDDS_PEERS / REHAB_FDDS_ROUNDS override (to measure).
const int kPeers = env_int("REHAB_FDDS_PEERS", 3);
const int kRounds = env_int("REHAB_FDDS_ROUNDS", 2);  // Debian's library fails every round; measurements use 4
constexpr uint16_t kBasePort = 17511;
const char* const kTopic = "rehab/test/tcp_mutual_dial";
// Every process runs kRunFor (so none leaves while the others still count it) and must have heard
// each other process in its last kFinalWindow.
constexpr auto kRunFor = std::chrono::seconds(14);
constexpr auto kFinalWindow = std::chrono::seconds(5);
constexpr auto kTeardownLimit = std::chrono::seconds(10);
constexpr auto kChildLimit = std::chrono::seconds(60);
// Failed body reads tolerated in all (teardown closes links mid-read); a spinning thread logs thousands a second.
constexpr int kTeardownBadBodyReads = 8;

uint16_t port_of(int round, int peer) { return static_cast<uint16_t>(kBasePort + round * 20 + peer); }

// Counts the Fast DDS log entries that mark a lost framing or a failed read; prints them with REHAB_FDDS_LOG=1.
class ErrorCounter : public fdds::LogConsumer {
 public:
  void Consume(const fdds::Log::Entry& e) override {
    if (e.message.find("bigger than buffer capacity") != std::string::npos) framing.fetch_add(1);
    if (e.message.find("Bad RTCP body size") != std::string::npos) bad_body.fetch_add(1);
    if (verbose && printed.fetch_add(1) < 60)
      std::fprintf(stderr, "[%d] %s: %s\n", static_cast<int>(getpid()),
                   e.context.category != nullptr ? e.context.category : "", e.message.c_str());
  }
  static std::atomic<int> framing;
  static std::atomic<int> bad_body;
  static std::atomic<int> printed;
  static bool verbose;
};
std::atomic<int> ErrorCounter::framing{0};
std::atomic<int> ErrorCounter::bad_body{0};
std::atomic<int> ErrorCounter::printed{0};
bool ErrorCounter::verbose = false;

class PerSender : public fdds::DataReaderListener {
 public:
  void on_data_available(fdds::DataReader* reader) override {
    rehab::msg::Heartbeat hb;
    fdds::SampleInfo si;
    while (reader->take_next_sample(&hb, &si) == ReturnCode_t::RETCODE_OK) {
      if (!si.valid_data) continue;
      std::lock_guard<std::mutex> lock(mutex);
      ++count[hb.participant_id().to_string()];
    }
  }
  std::map<std::string, int> snapshot() {
    std::lock_guard<std::mutex> lock(mutex);
    return count;
  }

 private:
  std::mutex mutex;
  std::map<std::string, int> count;
};

fdds::DomainParticipantQos peer_qos(int round, int self) {
  fdds::DomainParticipantQos q;
  q.name("peer-" + std::to_string(self));
  q.transport().use_builtin_transports = false;
  auto tcp = std::make_shared<eprosima::fastdds::rtps::TCPv4TransportDescriptor>();
  tcp->interfaceWhiteList.push_back("127.0.0.1");
  tcp->add_listener_port(port_of(round, self));
  q.transport().user_transports.push_back(tcp);
  for (int j = 0; j < kPeers; ++j) {
    if (j == self) continue;
    Locator_t peer;
    peer.kind = LOCATOR_KIND_TCPv4;
    IPLocator::setIPv4(peer, "127.0.0.1");
    IPLocator::setPhysicalPort(peer, port_of(round, j));  // logical port: Fast DDS fills the range
    q.wire_protocol().builtin.initialPeersList.push_back(peer);
  }
  q.wire_protocol().builtin.discovery_config.leaseDuration = {10, 0};
  q.wire_protocol().builtin.discovery_config.leaseDuration_announcementperiod = {1, 0};
  return q;
}

// One process of a round: writes "key value" lines to `out`, exits 0 after a clean teardown.
// REHAB_FDDS_STACKS=1: every thread's stack (gdb, on stderr) when a process wedges or crashes.
void print_stacks() {
  const std::string cmd = "gdb -p " + std::to_string(getpid()) + " -batch -ex 'thread apply all bt' 1>&2 2>/dev/null";
  (void)!std::system(cmd.c_str());
}
void stacks_on_crash(int sig) {
  print_stacks();  // not async-signal-safe: a diagnosis aid only, off by default
  std::signal(sig, SIG_DFL);
  std::raise(sig);
}

[[noreturn]] void run_peer(int round, int self, int out) {
  auto say = [out](const std::string& line) {
    const std::string l = line + "\n";
    (void)!::write(out, l.data(), l.size());
  };
  const bool stacks = std::getenv("REHAB_FDDS_STACKS") != nullptr;
  if (stacks) {
    std::signal(SIGABRT, stacks_on_crash);
    std::signal(SIGSEGV, stacks_on_crash);
  }
  ErrorCounter::verbose = std::getenv("REHAB_FDDS_LOG") != nullptr;
  fdds::Log::ClearConsumers();
  fdds::Log::RegisterConsumer(std::make_unique<ErrorCounter>());
  fdds::Log::SetVerbosity(ErrorCounter::verbose ? fdds::Log::Warning : fdds::Log::Error);

  auto* factory = fdds::DomainParticipantFactory::get_instance();
  fdds::DomainParticipant* p = factory->create_participant(44 + round, peer_qos(round, self));
  if (p == nullptr) {
    say("error cannot create the participant listening on " + std::to_string(port_of(round, self)));
    ::_exit(2);
  }
  fdds::TypeSupport type(new rehab::msg::HeartbeatPubSubType());
  type.register_type(p);
  fdds::Topic* topic = p->create_topic(kTopic, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  fdds::DataWriterQos wq = fdds::DATAWRITER_QOS_DEFAULT;
  wq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  wq.history().kind = fdds::KEEP_LAST_HISTORY_QOS;
  wq.history().depth = 1;
  fdds::DataWriter* writer = p->create_publisher(fdds::PUBLISHER_QOS_DEFAULT)->create_datawriter(topic, wq);
  fdds::DataReaderQos rq = fdds::DATAREADER_QOS_DEFAULT;
  rq.reliability().kind = fdds::RELIABLE_RELIABILITY_QOS;
  PerSender listener;
  fdds::DataReader* reader =
      p->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT)->create_datareader(topic, rq, &listener);
  if (writer == nullptr || reader == nullptr) {
    say("error cannot create the writer or the reader");
    ::_exit(2);
  }

  rehab::msg::Heartbeat hb;
  hb.participant_id("peer-" + std::to_string(self));
  hb.role("peer");
  uint64_t seq = 0;
  auto heard_all = [&](const std::map<std::string, int>& c, int at_least) {
    for (int j = 0; j < kPeers; ++j) {
      if (j == self) continue;
      const auto it = c.find("peer-" + std::to_string(j));
      if (it == c.end() || it->second < at_least) return false;
    }
    return true;
  };
  auto tick = [&] {
    hb.heartbeat_sequence(++seq);
    writer->write(&hb);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  };
  const auto start = Clock::now();
  bool all = false;
  while (Clock::now() - start < kRunFor - kFinalWindow) {
    tick();
    if (!all && heard_all(listener.snapshot(), 5)) {
      all = true;
      say("heard_all_after_ms " +
          std::to_string(std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - start).count()));
    }
  }
  if (!all && stacks) print_stacks();
  const auto before = listener.snapshot();
  while (Clock::now() - start < kRunFor) tick();
  const auto after = listener.snapshot();
  for (int j = 0; j < kPeers; ++j) {
    if (j == self) continue;
    const std::string name = "peer-" + std::to_string(j);
    const int b = before.count(name) != 0 ? before.at(name) : 0;
    const int a = after.count(name) != 0 ? after.at(name) : 0;
    say("heard " + name + " " + std::to_string(a) + " " + std::to_string(a - b));
  }

  // Before the teardown: deleting a participant closes links mid-read, which may log a failed read once.
  say("bad_body_running " + std::to_string(ErrorCounter::bad_body.load()));

  // Teardown, bounded: a wedged receive thread kept the participant's destructor from returning.
  std::mutex m;
  std::condition_variable cv;
  bool done = false;
  std::thread watchdog([&] {
    std::unique_lock<std::mutex> lock(m);
    if (!cv.wait_for(lock, kTeardownLimit, [&] { return done; })) {
      say("framing " + std::to_string(ErrorCounter::framing.load()));
      say("bad_body " + std::to_string(ErrorCounter::bad_body.load()));
      say("teardown_wedged 1");
      if (stacks) print_stacks();
      ::_exit(3);
    }
  });
  p->delete_contained_entities();
  factory->delete_participant(p);
  {
    std::lock_guard<std::mutex> lock(m);
    done = true;
  }
  cv.notify_one();
  watchdog.join();
  fdds::Log::Flush();
  say("framing " + std::to_string(ErrorCounter::framing.load()));
  say("bad_body " + std::to_string(ErrorCounter::bad_body.load()));
  say("teardown_wedged 0");
  ::_exit(0);
}

struct PeerResult {
  std::string output;
  int status = -1;  // waitpid status; -1: killed after kChildLimit
};

std::vector<PeerResult> run_round(int round) {
  std::vector<pid_t> pids;
  std::vector<int> fds;
  for (int i = 0; i < kPeers; ++i) {
    int pipefd[2];
    if (::pipe(pipefd) != 0) return {};
    const pid_t pid = ::fork();
    if (pid == 0) {
      ::close(pipefd[0]);
      run_peer(round, i, pipefd[1]);
    }
    ::close(pipefd[1]);
    pids.push_back(pid);
    fds.push_back(pipefd[0]);
  }
  std::vector<PeerResult> results(static_cast<std::size_t>(kPeers));
  std::vector<bool> exited(static_cast<std::size_t>(kPeers), false);
  const auto deadline = Clock::now() + kChildLimit;
  int left = kPeers;
  while (left > 0 && Clock::now() < deadline) {
    for (int i = 0; i < kPeers; ++i) {
      const auto k = static_cast<std::size_t>(i);
      char buf[4096];
      pollfd pfd{fds[k], POLLIN, 0};
      while (::poll(&pfd, 1, 0) > 0 && (pfd.revents & POLLIN) != 0) {
        const ssize_t n = ::read(fds[k], buf, sizeof buf);
        if (n <= 0) break;
        results[k].output.append(buf, static_cast<std::size_t>(n));
      }
      if (exited[k]) continue;
      int status = 0;
      if (::waitpid(pids[k], &status, WNOHANG) == pids[k]) {
        exited[k] = true;
        results[k].status = status;
        --left;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  for (int i = 0; i < kPeers; ++i) {
    const auto k = static_cast<std::size_t>(i);
    if (!exited[k]) {
      ::kill(pids[k], SIGKILL);
      ::waitpid(pids[k], nullptr, 0);
    }
    char buf[4096];
    for (ssize_t n; (n = ::read(fds[k], buf, sizeof buf)) > 0;) results[k].output.append(buf, static_cast<std::size_t>(n));
    ::close(fds[k]);
  }
  return results;
}

std::map<std::string, std::string> parse(const std::string& output, std::vector<std::string>& heard) {
  std::map<std::string, std::string> kv;
  std::istringstream lines(output);
  for (std::string line; std::getline(lines, line);) {
    const auto sp = line.find(' ');
    if (sp == std::string::npos) continue;
    const std::string key = line.substr(0, sp);
    if (key == "heard")
      heard.push_back(line.substr(sp + 1));
    else
      kv[key] = line.substr(sp + 1);
  }
  return kv;
}

TEST(FastddsTcpMutualDial, ListeningPeersThatDialEachOtherKeepTheirFramingAndData) {
  int failed_rounds = 0;
  // Peers that never heard one another at all: the open defect, seen in about
  // 1 round in 40 with 0005 (a pair counts twice, once from each side). More
  // than one pair in one run is not that rate: it fails.
  int never_heard = 0;
  for (int round = 0; round < kRounds; ++round) {
    const auto results = run_round(round);
    ASSERT_EQ(results.size(), static_cast<std::size_t>(kPeers)) << "cannot fork the peers of round " << round;
    bool round_ok = true;
    for (int i = 0; i < kPeers; ++i) {
      const auto& r = results[static_cast<std::size_t>(i)];
      std::vector<std::string> heard;
      const auto kv = parse(r.output, heard);
      const std::string who = "round " + std::to_string(round) + " peer-" + std::to_string(i);
      std::printf("%s (port %u): %s\n", who.c_str(), static_cast<unsigned>(port_of(round, i)),
                  [&] {
                    std::string s;
                    for (const auto& [k, v] : kv) s += k + "=" + v + " ";
                    for (const auto& h : heard) s += "[heard " + h + "] ";
                    return s;
                  }()
                      .c_str());
      auto fail = [&](const std::string& why) {
        round_ok = false;
        ADD_FAILURE() << who << ": " << why;
      };
      if (r.status == -1) {
        fail("still running after " + std::to_string(kChildLimit.count()) + " s, killed");
        continue;
      }
      if (kv.count("framing") != 0 && kv.at("framing") != "0")
        fail(kv.at("framing") + " TCP framing error(s) (\"Size of incoming TCP message is bigger than buffer capacity\")");
      if (kv.count("bad_body_running") != 0 && kv.at("bad_body_running") != "0")
        fail(kv.at("bad_body_running") + " failed TCP body read(s) (\"Bad RTCP body size\") while running");
      if (kv.count("bad_body") != 0 && std::atoi(kv.at("bad_body").c_str()) > kTeardownBadBodyReads)
        fail(kv.at("bad_body") + " failed TCP body reads (\"Bad RTCP body size\"): a receive thread spun on a closed socket");
      if (kv.count("teardown_wedged") != 0 && kv.at("teardown_wedged") != "0")
        fail("deleting the participant did not return within " + std::to_string(kTeardownLimit.count()) + " s");
      if (kv.count("error") != 0) fail(kv.at("error"));
      if (static_cast<int>(heard.size()) != kPeers - 1) fail("reported " + std::to_string(heard.size()) + " peers");
      for (const auto& h : heard) {
        std::istringstream in(h);
        std::string name;
        int total = 0, last = 0;
        in >> name >> total >> last;
        if (total == 0) {
          // The open defect (deploy/fastdds/README.md, "0005: status"): a pair
          // left with one connection whose other direction never dials again.
          std::printf("%s: never heard %s (open defect: a pair deaf from the start)\n", who.c_str(), name.c_str());
          ++never_heard;
        } else if (total < 5) fail("heard " + name + " " + std::to_string(total) + " times in all");
        else if (last <= 0) fail("heard " + name + " no more in the last " + std::to_string(kFinalWindow.count()) + " s");
      }
      if (!WIFEXITED(r.status) || WEXITSTATUS(r.status) != 0)
        fail("exited with status " + std::to_string(r.status));
    }
    if (!round_ok) ++failed_rounds;
  }
  std::printf("%d of %d rounds failed; %d peer(s) never heard another\n", failed_rounds, kRounds, never_heard);
  EXPECT_LE(never_heard, 2) << "more than one pair deaf from the start: not the rare open defect";
}

}  // namespace
