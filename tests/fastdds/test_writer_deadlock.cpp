// Regression test of the Fast DDS 2.9.1 writer / flow-controller deadlock
// (deploy/fastdds/patches/0001-flowcontroller-flush-before-releasing-writer.patch).
//
// One DeviceState writer (profiles rehab_local and device_state of
// deploy/dds/rehab_profiles.xml: RELIABLE, VOLATILE, KEEP_LAST 1000) publishes
// at a high rate while reader processes (fastdds_deadlock_reader) create and
// delete their readers, are stopped for a moment (SIGSTOP: they miss samples
// and ask for repairs when they run again) and are terminated or killed. Each
// deleted reader is a StatefulWriter::matched_reader_remove in this process,
// run by a receive thread while the flow controller's thread sends. The
// writer's process is pinned to one CPU: a receive thread woken when the flow
// controller's thread unlocks the writer then runs in the middle of that
// thread's loop, which is where the unpatched library deadlocks.
//
// A watchdog fails the test when no write() has returned for 5 s: it prints
// every thread's stack (gdb -batch) and ends the process (a deadlocked
// participant cannot be deleted), exit code 3.
//
// Two tests: the writer ASYNCHRONOUS (every sample through the flow
// controller's thread: wedges the unpatched library within seconds) and
// SYNCHRONOUS like the device's (only repairs go through that thread: wedges
// it less often).
//
// Environment (all optional): REHAB_FDDS_SECONDS (per test, 30),
// REHAB_FDDS_READERS (reader processes, 1: a removed reader is then the last
// one, and every sample still queued is removed with it), REHAB_FDDS_ONE_CPU
// (1), REHAB_FDDS_STALL_S (5), REHAB_FDDS_BURST and REHAB_FDDS_BURST_GAP_US
// (writes back to back, then a pause: 20 and 4000), REHAB_FDDS_SEED,
// REHAB_FDDS_STACKS (a file for the stacks besides stderr).
#include <gtest/gtest.h>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastrtps/types/TypesBase.h>

#include <link.h>
#include <sched.h>
#include <spawn.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <climits>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "rehab/msg/devicePubSubTypes.h"

extern char** environ;

namespace fdds = eprosima::fastdds::dds;
using eprosima::fastrtps::types::ReturnCode_t;
using Clock = std::chrono::steady_clock;

namespace {

int env_int(const char* name, int fallback) {
  const char* v = std::getenv(name);
  return (v != nullptr && *v != '\0') ? std::atoi(v) : fallback;
}

std::string env_str(const char* name, const std::string& fallback) {
  const char* v = std::getenv(name);
  return (v != nullptr && *v != '\0') ? std::string(v) : fallback;
}

std::string source_dir() {
  if (const char* s = std::getenv("REHAB_SOURCE_DIR")) return s;
  return REHAB_SOURCE_DIR_DEFAULT;
}

int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
}

// The libfastrtps this process loaded (Debian's and ours share a SONAME).
std::string loaded_fastrtps() {
  std::string found;
  dl_iterate_phdr(
      [](dl_phdr_info* info, size_t, void* out) {
        if (info->dlpi_name != nullptr && std::strstr(info->dlpi_name, "libfastrtps.so") != nullptr) {
          char real[PATH_MAX];
          *static_cast<std::string*>(out) = realpath(info->dlpi_name, real) != nullptr ? real : info->dlpi_name;
          return 1;
        }
        return 0;
      },
      &found);
  return found;
}

// Reader processes, reachable from the watchdog.
constexpr std::size_t kMaxReaders = 8;
std::array<std::atomic<pid_t>, kMaxReaders> g_readers{};

void kill_readers() {
  for (auto& p : g_readers) {
    const pid_t pid = p.exchange(0);
    if (pid > 0) {
      kill(pid, SIGKILL);
      waitpid(pid, nullptr, 0);
    }
  }
}

void dump_stacks(const std::string& file) {
  const std::string cmd = "gdb -batch -nx -p " + std::to_string(getpid()) +
                          " -ex 'set pagination off' -ex 'info threads' -ex 'thread apply all bt' 2>&1";
  FILE* out = file.empty() ? nullptr : std::fopen(file.c_str(), "w");
  FILE* gdb = popen(cmd.c_str(), "r");
  if (gdb == nullptr) {
    std::fprintf(stderr, "watchdog: cannot run gdb\n");
  } else {
    char line[4096];
    while (std::fgets(line, sizeof line, gdb) != nullptr) {
      std::fputs(line, stderr);
      if (out != nullptr) std::fputs(line, out);
    }
    pclose(gdb);
  }
  if (out != nullptr) std::fclose(out);
}

class MatchCounter : public fdds::DataWriterListener {
 public:
  void on_publication_matched(fdds::DataWriter*, const fdds::PublicationMatchedStatus& s) override {
    if (s.current_count_change > 0) matched.fetch_add(s.current_count_change);
    if (s.current_count_change < 0) removed.fetch_add(-s.current_count_change);
  }
  std::atomic<int> matched{0};
  std::atomic<int> removed{0};
};

pid_t spawn_reader(const std::string& profiles, int domain, const std::string& topic, unsigned seed) {
  const std::string exe = REHAB_DEADLOCK_READER;
  std::string dom = std::to_string(domain), sd = std::to_string(seed);
  std::vector<char*> argv{const_cast<char*>(exe.c_str()),
                          const_cast<char*>(profiles.c_str()),
                          dom.data(),
                          const_cast<char*>(topic.c_str()),
                          sd.data(),
                          nullptr};
  pid_t pid = 0;
  if (posix_spawn(&pid, exe.c_str(), nullptr, nullptr, argv.data(), environ) != 0) return -1;
  return pid;
}

// SIGTERM, then SIGKILL if the reader has not ended within 3 s.
void end_reader(pid_t pid, int sig) {
  kill(pid, SIGCONT);
  kill(pid, sig);
  const auto until = Clock::now() + std::chrono::seconds(3);
  while (waitpid(pid, nullptr, WNOHANG) == 0) {
    if (Clock::now() > until) {
      kill(pid, SIGKILL);
      waitpid(pid, nullptr, 0);
      return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

// Profiles are loaded once per process (a second load of the file fails).
bool load_profiles(const std::string& file) {
  static const bool loaded =
      fdds::DomainParticipantFactory::get_instance()->load_XML_profiles_file(file) == ReturnCode_t::RETCODE_OK;
  return loaded;
}

void publish_while_readers_come_and_go(bool async) {
  const int seconds = env_int("REHAB_FDDS_SECONDS", 30);
  const int readers = std::min<int>(env_int("REHAB_FDDS_READERS", 1), static_cast<int>(kMaxReaders));
  const bool one_cpu = env_int("REHAB_FDDS_ONE_CPU", 1) != 0;
  const int stall_s = env_int("REHAB_FDDS_STALL_S", 5);
  const unsigned seed =
      static_cast<unsigned>(env_int("REHAB_FDDS_SEED", static_cast<int>(std::random_device{}() & 0x7fffffff)));
  const std::string stacks_file = env_str("REHAB_FDDS_STACKS", "");
  const int burst = std::max(1, env_int("REHAB_FDDS_BURST", 20));
  const int burst_gap_us = env_int("REHAB_FDDS_BURST_GAP_US", 4000);
  const int domain = 42;
  const std::string topic_name = "rehab/test/writer_deadlock";
  const std::string profiles = source_dir() + "/deploy/dds/rehab_profiles.xml";

  std::setvbuf(stdout, nullptr, _IOLBF, 0);  // a run ended from outside still shows its lines
  const std::string lib = loaded_fastrtps();
  std::printf(
      "fastdds_writer_deadlock: library %s, mode %s, %d readers, %d s, one cpu %d, bursts of %d every %d us, "
      "seed %u\n",
      lib.c_str(), async ? "async" : "sync", readers, seconds, one_cpu ? 1 : 0, burst, burst_gap_us, seed);
#ifdef REHAB_FASTDDS_EXPECTED_LIBDIR
  // A binary built against the patched prefix must not run Debian's library.
  ASSERT_EQ(lib.rfind(REHAB_FASTDDS_EXPECTED_LIBDIR, 0), 0u) << "loaded " << lib;
#endif

  prctl(PR_SET_PTRACER, PR_SET_PTRACER_ANY);  // gdb, our child, may attach to us
  if (one_cpu) {
    // Threads created from here on (all of Fast DDS's) inherit the mask.
    cpu_set_t one;
    CPU_ZERO(&one);
    CPU_SET(static_cast<int>(sysconf(_SC_NPROCESSORS_ONLN) - 1), &one);
    ASSERT_EQ(sched_setaffinity(0, sizeof one, &one), 0);
  }

  auto* factory = fdds::DomainParticipantFactory::get_instance();
  ASSERT_TRUE(load_profiles(profiles)) << profiles;
  fdds::DomainParticipant* participant = factory->create_participant_with_profile(domain, "rehab_local");
  ASSERT_NE(participant, nullptr);
  fdds::TypeSupport type(new rehab::msg::DeviceStatePubSubType());
  ASSERT_EQ(type.register_type(participant), ReturnCode_t::RETCODE_OK);
  fdds::Topic* topic = participant->create_topic(topic_name, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  ASSERT_NE(topic, nullptr);
  fdds::Publisher* publisher = participant->create_publisher(fdds::PUBLISHER_QOS_DEFAULT);
  ASSERT_NE(publisher, nullptr);
  fdds::DataWriterQos wqos;
  ASSERT_EQ(publisher->get_datawriter_qos_from_profile("device_state", wqos), ReturnCode_t::RETCODE_OK);
  wqos.publish_mode().kind = async ? fdds::ASYNCHRONOUS_PUBLISH_MODE : fdds::SYNCHRONOUS_PUBLISH_MODE;
  MatchCounter counter;
  fdds::DataWriter* writer = publisher->create_datawriter(topic, wqos, &counter);
  ASSERT_NE(writer, nullptr);

  std::atomic<bool> stop{false};
  std::atomic<int64_t> last_return_ns{now_ns()};
  std::atomic<int64_t> max_gap_ns{0};
  std::atomic<uint64_t> writes{0};
  std::thread pub([&] {
    rehab::msg::DeviceState s;
    s.device_id("dev-deadlock-test");
    uint64_t seq = 0;
    while (!stop.load()) {
      s.sequence_number(++seq);
      s.cycle(seq);
      writer->write(&s);
      const int64_t t = now_ns();
      const int64_t gap = t - last_return_ns.exchange(t);
      if (gap > max_gap_ns.load()) max_gap_ns.store(gap);
      if (writes.fetch_add(1) % static_cast<uint64_t>(burst) == static_cast<uint64_t>(burst - 1)) {
        std::this_thread::sleep_for(std::chrono::microseconds(burst_gap_us));
      }
    }
  });

  std::atomic<bool> watch{true};
  std::atomic<int> cycle{0};
  const int64_t start_ns = now_ns();
  std::thread watchdog([&] {
    while (watch.load()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      const double idle_s = static_cast<double>(now_ns() - last_return_ns.load()) * 1e-9;
      if (idle_s > stall_s) {
        std::fprintf(stderr,
                     "fastdds_writer_deadlock: WEDGED (%s) %.1f s into the run: no write() returned for %.1f s "
                     "(cycle %d, %llu writes, %d readers removed); stacks:\n",
                     async ? "async" : "sync", static_cast<double>(now_ns() - start_ns) * 1e-9 - idle_s, idle_s,
                     cycle.load(), static_cast<unsigned long long>(writes.load()), counter.removed.load());
        dump_stacks(stacks_file);
        kill_readers();
        std::fprintf(stderr, "fastdds_writer_deadlock: FAILED: the writer deadlocked (library %s)\n", lib.c_str());
        std::fflush(nullptr);
        _exit(3);
      }
    }
  });

  std::mt19937 rng(seed);
  auto ms = [&](int lo, int hi) { return std::chrono::milliseconds(std::uniform_int_distribution<int>(lo, hi)(rng)); };
  for (int i = 0; i < readers; ++i)
    g_readers[static_cast<std::size_t>(i)] = spawn_reader(profiles, domain, topic_name, static_cast<unsigned>(rng()));
  int stops = 0, terms = 0, kills = 0;
  const auto deadline = Clock::now() + std::chrono::seconds(seconds);
  while (Clock::now() < deadline) {
    std::this_thread::sleep_for(ms(100, 400));
    cycle.fetch_add(1);
    auto& slot = g_readers[static_cast<std::size_t>(std::uniform_int_distribution<int>(0, readers - 1)(rng))];
    const pid_t pid = slot.load();
    if (pid <= 0) continue;
    const int what = std::uniform_int_distribution<int>(0, 9)(rng);
    if (what < 7) {
      // Stopped, it misses samples; run again, it asks for repairs and, its
      // reader's time being up, deletes that reader at once.
      kill(pid, SIGSTOP);
      std::this_thread::sleep_for(ms(50, 300));
      kill(pid, SIGCONT);
      ++stops;
    } else {
      // Terminated (its participant leaves at once) or killed (it leaves at
      // the end of its lease), then replaced.
      slot.store(0);
      end_reader(pid, what < 9 ? SIGTERM : SIGKILL);
      (what < 9 ? terms : kills)++;
      slot.store(spawn_reader(profiles, domain, topic_name, static_cast<unsigned>(rng())));
    }
  }

  stop.store(true);
  pub.join();
  for (auto& p : g_readers) {
    const pid_t pid = p.exchange(0);
    if (pid > 0) end_reader(pid, SIGTERM);
  }
  std::printf(
      "fastdds_writer_deadlock: not wedged (%s): %d cycles (%d stops, %d terminations, %d kills), %llu writes, "
      "%d readers matched, %d removed, longest write() gap %.1f ms\n",
      async ? "async" : "sync", cycle.load(), stops, terms, kills, static_cast<unsigned long long>(writes.load()),
      counter.matched.load(), counter.removed.load(), static_cast<double>(max_gap_ns.load()) * 1e-6);
  // The teardown is watched too: a deadlocked writer cannot be deleted.
  last_return_ns.store(now_ns());
  participant->delete_contained_entities();
  factory->delete_participant(participant);
  watch.store(false);
  watchdog.join();

  // The test only proves something if readers really went away under it.
  EXPECT_GE(counter.removed.load(), 20);
}

// The reliable reproduction: every sample goes through the flow controller's
// thread, and each deleted reader (the only one) takes the queued samples
// with it.
TEST(FastddsWriterDeadlock, AsyncWriterKeepsPublishingWhileRemoteReadersComeAndGo) {
  publish_while_readers_come_and_go(true);
}

// The device's device_state writer: samples are sent by the publishing
// thread, repairs by the flow controller's (rarer to hit).
TEST(FastddsWriterDeadlock, SyncWriterKeepsPublishingWhileRemoteReadersComeAndGo) {
  publish_while_readers_come_and_go(false);
}

}  // namespace
