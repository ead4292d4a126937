// Regression test of the stateless (handshake) writer's history race of Fast
// DDS 2.9.1 (deploy/fastdds/patches/0015-stateless-history-remove-under-one-lock.patch,
// its first part).
//
// WriterHistory::remove_change_and_reuse (which remove_change(sequence number)
// calls) looked a change up with find_change() and erased it with
// remove_change(iterator), each under a hold of its own of the writer's mutex.
// A change erased by another thread in between left the iterator past the end
// of the history: the change looked up was not erased but was returned, and
// then released (remove_change) or added again (remove_change_and_reuse and
// add_change, as SecurityManager's handshake resends do). Either way a change
// stayed in the history after it had gone back to the writer's pool, or was in
// it twice, and deleting the writer released it a second time and aborted on
// `change->writerGUID == m_guid` (RTPSWriter::release_change): the teardown
// abort of secure participants. SecurityManager changes the stateless writer's
// history from the event thread and from receive threads at once.
//
// The test makes that window certain instead of waiting for the scheduler. In
// a child process (the abort must be observable), a participant on the
// in-process inject transport (no sockets, no discovery) has a best-effort
// writer (a StatelessWriter, the handshake writer's class; checked) whose
// history has the handshake writer's attributes and holds two changes,
// [Y, X]. Thread A removes X (case "release"), or takes it out with
// remove_change_and_reuse and adds it again (case "reuse"). When A's lookup
// has matched X (matches_change, overridden here, runs under the lookup's
// hold), A's next lock of the writer's mutex (the erase's) first hands over
// to thread B: B tries the writer's mutex (pthread_mutex_trylock). Free: the
// window is open, and A waits until B has removed Y entirely. Held (by A,
// since nothing else in the process takes it): A is still inside one hold,
// B's removal has to wait for A, and A goes on at once. The library's
// pthread_mutex_lock resolves to this executable's, as in
// test_tcp_bind_response.cpp. No wait depends on timing; a 10 s deadline is
// only a fallback against a hang, and fails the case.
//
// Checks: A's call succeeded, the history holds exactly the changes it should
// (none, or X once), each of this writer and none twice, the handover
// happened exactly once (else the interposition did not reach the library and
// the test proves nothing); then the writer is deleted, and the child exits 0.
// Unpatched (rehab.14, 0001-0013): the history still holds X after its
// release, or holds X twice (printed), and deleting the writer aborts (the
// child dies with SIGABRT). With 0015: both cases pass, in milliseconds.
// Inside deploy/netns-exec like every DDS test (ctest label dds).
#include <gtest/gtest.h>
#include <pthread.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <iterator>
#include <limits>
#include <memory>
#include <thread>

#include <fastdds/rtps/RTPSDomain.h>
#include <fastdds/rtps/attributes/HistoryAttributes.h>
#include <fastdds/rtps/attributes/RTPSParticipantAttributes.h>
#include <fastdds/rtps/attributes/WriterAttributes.h>
#include <fastdds/rtps/common/CacheChange.h>
#include <fastdds/rtps/history/WriterHistory.h>
#include <fastdds/rtps/participant/RTPSParticipant.h>
#include <fastdds/rtps/writer/RTPSWriter.h>
#include <fastdds/rtps/writer/StatelessWriter.h>

#include "tests/fastdds/support/inject_transport.hpp"

namespace {

namespace frtps = eprosima::fastrtps::rtps;
using Clock = std::chrono::steady_clock;

// Fallback only: B's trylock and B's removal of Y take microseconds.
constexpr auto kHandOverDeadline = std::chrono::seconds(10);

pthread_mutex_t* g_writer_mutex = nullptr;  // the writer's (std::recursive_timed_mutex's)
std::thread::id g_thread_a;
frtps::SequenceNumber_t g_hand_over_on;  // X's sequence number
thread_local bool t_hand_over_next_lock = false;

std::atomic<bool> g_b_go{false};      // A: B may probe the mutex and remove Y
std::atomic<bool> g_b_probed{false};  // B: g_window_open is set
std::atomic<bool> g_window_open{false};
std::atomic<bool> g_b_done{false};    // B: Y removed
std::atomic<int> g_handovers{0};
std::atomic<bool> g_hand_over_timed_out{false};

bool wait_until(const std::atomic<bool>& flag, Clock::time_point deadline) {
  while (!flag.load()) {
    if (Clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

// Thread A, at its first lock of the writer's mutex after its lookup matched X
// (remove_change(iterator)'s): thread B probes the mutex; if it was free (A
// holds nothing between the lookup and the erase), A lets B remove Y first.
void hand_over() {
  g_handovers.fetch_add(1);
  const auto deadline = Clock::now() + kHandOverDeadline;
  g_b_go.store(true);
  bool ok = wait_until(g_b_probed, deadline);
  if (ok && g_window_open.load()) ok = wait_until(g_b_done, deadline);
  if (!ok) g_hand_over_timed_out.store(true);
}

}  // namespace

// Every pthread_mutex_lock of the process (the library's std::recursive_timed_mutex::lock
// calls it through the PLT).
extern "C" int pthread_mutex_lock(pthread_mutex_t* mutex) {
  if (t_hand_over_next_lock && mutex == g_writer_mutex) {
    t_hand_over_next_lock = false;
    const int saved = errno;
    hand_over();
    errno = saved;
  }
  // The lock itself: glibc's timed lock with no deadline that matters (dlsym, to reach the real
  // pthread_mutex_lock, would itself lock). It handles recursive mutexes like the plain lock.
  const timespec never{std::numeric_limits<time_t>::max() / 2, 0};
  return pthread_mutex_clocklock(mutex, CLOCK_MONOTONIC, &never);
}

namespace {

// The lookup of X by thread A arms the handover; the library's find_change calls this for each
// change of the history, under the writer's mutex.
class HandOverHistory : public frtps::WriterHistory {
 public:
  using frtps::WriterHistory::WriterHistory;
  bool matches_change(const frtps::CacheChange_t* inner, frtps::CacheChange_t* outer) override {
    const bool match = frtps::WriterHistory::matches_change(inner, outer);
    if (match && std::this_thread::get_id() == g_thread_a && outer->sequenceNumber == g_hand_over_on) {
      t_hand_over_next_lock = true;
    }
    return match;
  }
};

enum class Mode { kRelease, kReuse };

// Child exit codes; an unpatched library aborts (SIGABRT) in removeRTPSWriter
// after the child printed the inconsistent history, before it can exit 1.
constexpr int kConsistent = 0;
constexpr int kInconsistent = 1;
constexpr int kNoHandOver = 2;  // the interposition or the hook was not reached, or a deadline passed
constexpr int kSetUp = 3;

int child(Mode mode) {
  frtps::RTPSParticipantAttributes pattr;
  pattr.setName("history_reuse");
  pattr.builtin.discovery_config.discoveryProtocol = frtps::DiscoveryProtocol_t::NONE;
  pattr.builtin.use_WriterLivelinessProtocol = false;
  pattr.useBuiltinTransports = false;
  pattr.userTransports.push_back(std::make_shared<rehab::fastdds_test::InjectTransportDescriptor>());
  frtps::RTPSParticipant* part = frtps::RTPSDomain::createParticipant(0, pattr);
  if (part == nullptr) return kSetUp;

  int rc = kSetUp;
  {
    // The handshake writer's history (SecurityManager::create_participant_stateless_message_pool).
    const frtps::HistoryAttributes hattr(frtps::PREALLOCATED_WITH_REALLOC_MEMORY_MODE, 512, 20, 100);
    HandOverHistory history(hattr);
    // The handshake writer's attributes (SecurityManager::create_participant_stateless_message_writer):
    // best effort, so a StatelessWriter, which takes its mutex only when its history or the caller does.
    frtps::WriterAttributes watt;
    watt.endpoint.reliabilityKind = frtps::BEST_EFFORT;
    watt.endpoint.topicKind = frtps::NO_KEY;
    frtps::RTPSWriter* writer = frtps::RTPSDomain::createRTPSWriter(part, watt, &history);
    if (writer == nullptr || dynamic_cast<frtps::StatelessWriter*>(writer) == nullptr) {
      if (writer != nullptr) frtps::RTPSDomain::removeRTPSWriter(writer);
      frtps::RTPSDomain::removeRTPSParticipant(part);
      return kSetUp;
    }
    auto add = [&]() -> frtps::CacheChange_t* {
      frtps::CacheChange_t* ch = writer->new_change([]() -> uint32_t { return 16; }, frtps::ALIVE);
      if (ch == nullptr) return nullptr;
      if (ch->serializedPayload.data != nullptr) std::memset(ch->serializedPayload.data, 0, 16);
      ch->serializedPayload.length = 16;
      return history.add_change(ch) ? ch : nullptr;
    };
    frtps::CacheChange_t* y = add();
    frtps::CacheChange_t* x = add();
    if (y != nullptr && x != nullptr) {
      const frtps::SequenceNumber_t y_seq = y->sequenceNumber;
      g_hand_over_on = x->sequenceNumber;
      g_writer_mutex = writer->getMutex().native_handle();
      g_thread_a = std::this_thread::get_id();

      std::thread b([&] {
        wait_until(g_b_go, Clock::time_point::max());
        // Can another thread take the writer's mutex while A is between its lookup and its erase?
        if (pthread_mutex_trylock(g_writer_mutex) == 0) {
          pthread_mutex_unlock(g_writer_mutex);
          g_window_open.store(true);
        }
        g_b_probed.store(true);
        history.remove_change(y_seq);  // as another participant's message removed meanwhile
        g_b_done.store(true);
      });
      bool a_ok = false;
      if (mode == Mode::kRelease) {
        // As SecurityManager::remove_discovered_participant_info removes a participant's message.
        a_ok = history.remove_change(g_hand_over_on);
      } else {
        // As resend_handshake_message_token and process_participant_stateless_message resend one.
        frtps::CacheChange_t* again = history.remove_change_and_reuse(g_hand_over_on);
        a_ok = again == x && history.add_change(again);
      }
      g_b_go.store(true);  // B must end even if the handover never came
      b.join();

      const size_t expected = mode == Mode::kRelease ? 0 : 1;
      bool consistent = a_ok && history.getHistorySize() == expected;
      for (auto i = history.changesBegin(); i != history.changesEnd(); ++i) {
        for (auto j = std::next(i); j != history.changesEnd(); ++j) consistent = consistent && *i != *j;
        consistent = consistent && (*i)->writerGUID == writer->getGuid();
      }
      const bool handed_over = g_handovers.load() == 1 && !g_hand_over_timed_out.load();
      std::printf("%s: A's call %s; handovers %d%s, window between lookup and erase %s; "
                  "history %zu (expected %zu): %s\n",
                  mode == Mode::kRelease ? "remove_change" : "remove_change_and_reuse + add_change",
                  a_ok ? "succeeded" : "failed", g_handovers.load(),
                  g_hand_over_timed_out.load() ? " (deadline passed)" : "",
                  g_window_open.load() ? "OPEN (B removed Y inside it)" : "closed (B waited for A)",
                  history.getHistorySize(), expected, consistent ? "consistent" : "INCONSISTENT");
      std::fflush(stdout);
      rc = !handed_over ? kNoHandOver : consistent ? kConsistent : kInconsistent;
    }
    // Unpatched: RTPSWriter::deinit releases X a second time and aborts.
    frtps::RTPSDomain::removeRTPSWriter(writer);
  }
  frtps::RTPSDomain::removeRTPSParticipant(part);
  return rc;
}

void run(Mode mode) {
  std::fflush(stdout);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0) << std::strerror(errno);
  if (pid == 0) _exit(child(mode));
  // Fallback deadline only (the child takes milliseconds): a hung child is killed and fails the case.
  const auto deadline = Clock::now() + std::chrono::seconds(30);
  int status = 0;
  pid_t waited = 0;
  while ((waited = waitpid(pid, &status, WNOHANG)) == 0 && Clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  if (waited == 0) {
    kill(pid, SIGKILL);
    waitpid(pid, &status, 0);
    FAIL() << "the child did not end in 30 s (killed)";
  }
  ASSERT_EQ(waited, pid) << std::strerror(errno);
  if (WIFSIGNALED(status)) {
    FAIL() << "child killed by signal " << WTERMSIG(status)
           << (WTERMSIG(status) == SIGABRT
                   ? " (SIGABRT: RTPSWriter::release_change, change->writerGUID == m_guid: deleting the "
                     "writer released a change the history still held after its release)"
                   : "");
  }
  ASSERT_TRUE(WIFEXITED(status));
  switch (WEXITSTATUS(status)) {
    case kConsistent: break;
    case kInconsistent:
      FAIL() << "the writer's history was inconsistent after the removals (printed above)";
      break;
    case kNoHandOver:
      FAIL() << "the handover did not happen exactly once: the test proves nothing";
      break;
    case kSetUp:
      FAIL() << "cannot create the participant, the writer or its two changes";
      break;
    default:
      FAIL() << "child exit " << WEXITSTATUS(status);
  }
}

TEST(FastddsWriterHistory, RemovalRacingAnotherRemovalReleasesOnlyItsChange) { run(Mode::kRelease); }
TEST(FastddsWriterHistory, ReuseRacingAnotherRemovalKeepsOneCopy) { run(Mode::kReuse); }

}  // namespace
