// Regression test of concurrent DDS-Security handshakes and the secure
// teardown (deploy/fastdds/patches/0008-tcp-receiver-in-use-count.patch):
// many secure homes that discover and authenticate with one clinic-like
// participant at the same time, then its teardown.
//
// Topology as in the load benchmark (tests/bench/run_bench_load.sh, secure
// mode, no stagger): one participant per process. Each round runs in a
// process of its own, which forks HOMES child processes before it touches
// Fast DDS; it then makes
// the "clinic" (rehab_wan_secure without shared memory, TCP listening on
// 127.0.0.1, its own identity) with a heartbeat writer (partition "clinic")
// and a device_info reader (device/*), and releases the homes at once. Each
// home (the same device identity, no listening port, the clinic as its TCP
// peer) writes a DeviceInfo and reads the heartbeat. The round passes when,
// within MATCH_S, every home heard a heartbeat and the clinic received every
// home's DeviceInfo; then the clinic is deleted while the homes still send
// (a clinic service stopped with its homes online), then the homes, and
// every process must have exited 0. A heap corruption at teardown aborts the
// parent (glibc's checks, at the latest in the allocations that follow the
// teardown) or a child: the test fails by that signal (exit 128 + signal).
//
//   fastdds_secure_handshake_storm [HOMES] [ROUNDS] [MATCH_S]   (16 3 30)
//
// Needs deploy/security/rehab-pki (REHAB_SOURCE_DIR, else the source dir this
// was built from) and runs inside deploy/netns-exec. Exit 0: every round
// passed (at most two homes of a round may stay unmatched, reported); 2: more did not match in time, after the two re-runs the test
// allows in all (it names the homes); 3: set-up failed; 4: a home crashed or
// exited non-zero otherwise; 128 + signal: a process crashed.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "device/dds/dds.hpp"
#include "devicePubSubTypes.h"

namespace rdds = rehab::dds;
namespace fs = std::filesystem;
using namespace std::chrono_literals;
using clk = std::chrono::steady_clock;

namespace {

constexpr int kClinicPort = 11900;
const char* const kDeviceId = "storm-001";

int run(const std::string& cmd) {
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128;
}

// rehab_wan_secure without the shared-memory transport: homes are separate
// hosts (as the benchmark's bench_home_* copies).
bool write_profiles(const std::string& src, const std::string& out) {
  std::ifstream in(src + "/deploy/dds/rehab_profiles.xml");
  std::stringstream ss;
  ss << in.rdbuf();
  std::string xml = ss.str();
  const auto p = xml.find("profile_name=\"rehab_wan_secure\"");
  if (p == std::string::npos) return false;
  const std::string shm = "<transport_id>rehab_shm</transport_id>";
  const auto s = xml.find(shm, p);
  const auto end = xml.find("</participant>", p);
  if (s == std::string::npos || s > end) return false;
  xml.erase(s, shm.size());
  std::ofstream(out) << xml;
  return true;
}

rdds::ParticipantOptions options(const std::string& profiles, const std::string& identity) {
  rdds::ParticipantOptions o;
  o.profiles_file = profiles;
  o.profile = "rehab_wan_secure";
  o.security.directory = identity;
  o.require_security = true;
  return o;
}

// A home (child process): released by a byte on `go`, reports "OK"/"FAIL
// reason" on `report`, deletes its participant when `stop` closes.
int home_main(int index, const std::string& profiles, const std::string& pki, int go, int report, int stop,
              int match_s) {
  char b = 0;
  if (read(go, &b, 1) != 1) return 3;
  auto o = options(profiles, pki + "/identities/device-" + kDeviceId);
  o.name = "storm-home-" + std::to_string(index);
  o.peers = "127.0.0.1:" + std::to_string(kClinicPort);
  auto say = [&](const std::string& line) {
    const std::string l = line + "\n";
    (void)!write(report, l.data(), l.size());
  };
  auto p = rdds::Participant::create(o);
  if (!p) {
    say("FAIL home " + std::to_string(index) + ": " + p.error().message);
    return 3;
  }
  const rdds::EndpointOptions own{.partitions = {rdds::partition::device(kDeviceId)}};
  const rdds::EndpointOptions clinic{.partitions = {rdds::partition::kClinic}};
  auto iw = (*p)->writer<rehab::msg::DeviceInfoPubSubType>(rdds::topic::kDeviceInfo, "device_info", own);
  auto hr = (*p)->reader<rehab::msg::HeartbeatPubSubType>(rdds::topic::kHeartbeat, "heartbeat", clinic);
  if (!iw || !hr) {
    say("FAIL home " + std::to_string(index) + ": " + (iw ? hr.error().message : iw.error().message));
    return 3;
  }
  rehab::msg::DeviceInfo info;
  info.device_id(kDeviceId);
  info.serial("STORM-" + std::to_string(index));
  (*iw)->write(info);
  const auto deadline = clk::now() + std::chrono::seconds(match_s);
  int heard = 0;
  while (heard == 0 && clk::now() < deadline) {
    (*hr)->wait(100ms);
    heard += static_cast<int>((*hr)->take([](const rehab::msg::Heartbeat&, const rdds::fdds::SampleInfo&) {}));
  }
  say((heard > 0 ? "OK home " : "FAIL home ") + std::to_string(index) + " heartbeat_writers=" +
      std::to_string((*hr)->matched()) + " alive=" + std::to_string((*hr)->alive_writers()) +
      " info_readers=" + std::to_string((*iw)->matched()));
  // Until told to stop, keep the clinic's channel to this home busy (as a
  // home's state stream does): its teardown then meets channel threads
  // inside the receiver.
  fcntl(stop, F_SETFL, fcntl(stop, F_GETFL) | O_NONBLOCK);
  for (;;) {
    const ssize_t n = read(stop, &b, 1);
    if (n == 0 || (n < 0 && errno != EAGAIN)) break;
    (*iw)->write(info);
    std::this_thread::sleep_for(5ms);
  }
  hr->reset();
  iw->reset();
  p->reset();
  return heard > 0 ? 0 : 2;
}

constexpr int kUnmatchedAllowed = 2;

// One round; 0 passed, 2 more than kUnmatchedAllowed homes not matched, 3
// set-up, 4 a home crashed or exited with another non-zero code.
int round_main(int round, int homes, const std::string& profiles, const std::string& pki, int match_s) {
  int go[2], report[2], stop[2];
  if (pipe(go) != 0 || pipe(report) != 0 || pipe(stop) != 0) return 3;
  std::vector<pid_t> kids;
  for (int i = 0; i < homes; ++i) {
    const pid_t k = fork();
    if (k == 0) {
      close(go[1]);
      close(report[0]);
      close(stop[1]);
      std::fflush(stdout);
      std::_Exit(home_main(i, profiles, pki, go[0], report[1], stop[0], match_s));
    }
    kids.push_back(k);
  }
  close(go[0]);
  close(report[1]);
  close(stop[0]);

  auto o = options(profiles, pki + "/identities/clinic");
  o.name = "storm-clinic";
  o.tcp_listening_port = kClinicPort;
  o.peers = "127.0.0.1:" + std::to_string(kClinicPort + 1);  // nobody: the homes connect to it
  auto clinic = rdds::Participant::create(o);
  if (!clinic) {
    std::fprintf(stderr, "clinic: %s\n", clinic.error().message.c_str());
    return 3;
  }
  auto hw = (*clinic)->writer<rehab::msg::HeartbeatPubSubType>(rdds::topic::kHeartbeat, "heartbeat",
                                                              {.partitions = {rdds::partition::kClinic}});
  auto ir = (*clinic)->reader<rehab::msg::DeviceInfoPubSubType>(rdds::topic::kDeviceInfo, "device_info",
                                                                {.partitions = {rdds::partition::kAllDevices}});
  if (!hw || !ir) {
    std::fprintf(stderr, "clinic: %s\n", (hw ? ir.error().message : hw.error().message).c_str());
    return 3;
  }
  const auto t0 = clk::now();
  // All homes at once.
  const std::string all(static_cast<size_t>(homes), 'g');
  if (write(go[1], all.data(), all.size()) != static_cast<ssize_t>(all.size())) return 3;

  std::set<std::string> infos;  // the homes' participants the clinic heard from
  std::atomic<bool> beating{true};
  std::thread beat([&] {
    rehab::msg::Heartbeat h;
    h.participant_id("storm-clinic");
    h.role("clinic");
    for (unsigned long long seq = 1; beating; ++seq) {
      h.heartbeat_sequence(seq);
      (*hw)->write(h);
      std::this_thread::sleep_for(100ms);
    }
  });
  // The homes' reports (one line each) and the clinic's DeviceInfo samples.
  std::string buf;
  int reported = 0, ok = 0;
  std::vector<std::string> failures;
  const auto deadline = t0 + std::chrono::seconds(match_s + 10);
  fcntl(report[0], F_SETFL, fcntl(report[0], F_GETFL) | O_NONBLOCK);
  while (clk::now() < deadline &&
         !(reported == homes && (static_cast<int>(infos.size()) == homes || !failures.empty()))) {
    (*ir)->wait(50ms);
    (*ir)->take([&](const rehab::msg::DeviceInfo&, const rdds::fdds::SampleInfo& si) {
      std::ostringstream g;
      g << rdds::participant_of(si);
      infos.insert(g.str());
    });
    char c[512];
    const ssize_t n = read(report[0], c, sizeof c);
    if (n > 0) buf.append(c, static_cast<size_t>(n));
    for (auto nl = buf.find('\n'); nl != std::string::npos; nl = buf.find('\n')) {
      const std::string line = buf.substr(0, nl);
      buf.erase(0, nl + 1);
      ++reported;
      if (line.rfind("OK ", 0) == 0) {
        ++ok;
      } else {
        failures.push_back(line);
      }
    }
  }
  const double match_time = std::chrono::duration<double>(clk::now() - t0).count();
  const int hb_readers = (*hw)->matched();
  beating = false;
  beat.join();
  // Teardown: the clinic first, while every home still sends (a clinic
  // service stopped with its homes online), then the homes.
  ir->reset();
  hw->reset();
  clinic->reset();
  // Allocations of the size of what the teardown freed: a freed block that a
  // thread wrote to afterwards trips glibc's heap checks here (abort).
  {
    std::vector<void*> blocks;
    for (int i = 0; i < 256; ++i) blocks.push_back(std::malloc(56));
    for (void* b : blocks) std::free(b);
  }
  close(stop[1]);
  int bad_exit = 0;
  for (pid_t k : kids) {
    int st = 0;
    waitpid(k, &st, 0);
    // Exit 2: a home that heard nothing (see below), not a teardown failure.
    if (!WIFEXITED(st) || (WEXITSTATUS(st) != 0 && WEXITSTATUS(st) != 2)) {
      ++bad_exit;
      std::printf("  round %d: home pid %d %s %d\n", round, static_cast<int>(k),
                  WIFSIGNALED(st) ? "killed by signal" : "exited", WIFSIGNALED(st) ? WTERMSIG(st) : WEXITSTATUS(st));
    }
  }
  std::printf("round %d: %d homes, %d heard the clinic, clinic heard %zu, clinic heartbeat readers %d, %.1f s; "
              "homes exited non-zero: %d\n",
              round, homes, ok, infos.size(), hb_readers, match_time, bad_exit);
  for (const auto& f : failures) std::printf("  %s\n", f.c_str());
  std::fflush(stdout);
  close(go[1]);
  close(report[0]);
  if (bad_exit != 0) return 4;
  // Homes that never matched, 1-2 of 16 in some rounds with every library
  // before patch 0009 (a TCP client never discovered; whether 0009 is their
  // cure is not shown: deploy/fastdds/README.md, "0009: the reproduction"):
  // up to kUnmatchedAllowed of them leave the teardown this test is for with
  // enough connected homes, so the round counts, said aloud.
  const int unmatched = homes - std::min(ok, static_cast<int>(infos.size()));
  if (unmatched > kUnmatchedAllowed) return 2;
  if (unmatched > 0)
    std::printf("round %d: %d home(s) never matched (a TCP client never discovered); the teardown was tested with "
                "the other %d\n", round, unmatched, homes - unmatched);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const int homes = argc > 1 ? std::atoi(argv[1]) : 16;
  const int rounds = argc > 2 ? std::atoi(argv[2]) : 3;
  const int match_s = argc > 3 ? std::atoi(argv[3]) : 30;  // matched in 1.6-14 s at load 10-30
  const char* env_src = std::getenv("REHAB_SOURCE_DIR");
  const std::string src = env_src ? env_src : REHAB_SOURCE_DIR_DEFAULT;
  char tmpl[] = "/tmp/rehab-handshake-storm.XXXXXX";
  if (mkdtemp(tmpl) == nullptr) return 3;
  const std::string dir = tmpl, pki = dir + "/pki", profiles = dir + "/profiles.xml";
  const std::string tool = "'" + src + "/deploy/security/rehab-pki'";
  const std::string q = " --pki '" + pki + "' >/dev/null";
  if (run(tool + " init" + q) != 0 || run(tool + " governance" + q) != 0 ||
      run(tool + " identity --role clinic" + q) != 0 ||
      run(tool + " identity --role device --device-id " + kDeviceId + q) != 0 || !write_profiles(src, profiles)) {
    std::fprintf(stderr, "set-up failed (rehab-pki, profiles from %s)\n", src.c_str());
    return 3;
  }
  signal(SIGPIPE, SIG_IGN);
  int rc = 0;
  int retries = 0;
  for (int r = 1; r <= rounds && rc == 0; ++r) {
    // Each round's clinic in a process of its own, as a restarted service:
    // a second TCP-listening participant on the same port in one process
    // matched 1 of 16 homes (a separate matter, not this test's).
    const pid_t k = fork();
    if (k == 0) {
      std::fflush(stdout);
      std::_Exit(round_main(r, homes, profiles, pki, match_s));
    }
    int st = 0;
    waitpid(k, &st, 0);
    if (WIFSIGNALED(st)) {
      std::printf("round %d: the clinic's process was killed by signal %d\n", r, WTERMSIG(st));
      rc = 128 + WTERMSIG(st);
    } else {
      rc = WEXITSTATUS(st);
    }
    // A home that never matched is not this test's defect (a TCP client the
    // listener never discovered, see above); such a round is run again, twice
    // at most. A crash is never retried.
    if (rc == 2 && retries < 2) {
      ++retries;
      std::printf("round %d: not every home matched; run again (%d of 2)\n", r, retries);
      rc = 0;
      --r;
    }
  }
  fs::remove_all(dir);
  std::printf("%s\n", rc == 0 ? "every round passed" : "FAILED");
  return rc;
}
