// Regression test of the Fast DDS 2.9.1 "TCP client never discovered" defect
// (deploy/fastdds/patches/0009-tcp-bind-response-before-first-port.patch).
//
// A TCP participant without a listening port (a home dialling the clinic)
// opens its connection to its initial peer in OpenOutputChannel: connect()
// (asynchronous), then the channel's first logical port is added. Once
// connected, the channel's receive thread sends BIND_CONNECTION_REQUEST.
// Unpatched, a successful BIND_CONNECTION_RESPONSE was acted on only if a
// logical port was pending: one that came back before OpenOutputChannel had
// added the port (the creating thread preempted, as on a loaded machine) was
// ignored, the channel waited for a bind response for ever, its port stayed
// pending (requests go out only on an established channel) and the client
// never sent the listener anything it could discover it by. The connection
// stays established; nothing is logged.
//
// The test makes that preemption happen every time, by interposing three
// functions the library's asio calls through the PLT on the creating thread
// inside OpenOutputChannel: connect() (noting the sockets that connect to the
// listener), epoll_ctl() (the reactor adding EPOLLOUT to such a socket, which
// hands the connect's completion to asio's thread), and pthread_mutex_lock():
// the creating thread's next lock after that registration (at the latest
// add_logical_port's) waits kConnectDelay first, by which the bind exchange
// on loopback has long finished. In kRounds rounds, kClients TCP participants
// without a listening port are made with the listener as initial peer; the
// listener must discover every one of them, and each of them the listener,
// within kDiscoveredWithin. Unpatched (rehab.9) no client is discovered.
// Inside deploy/netns-exec (ctest label dds).
#include <gtest/gtest.h>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/rtps/transport/TCPv4TransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>

#include <arpa/inet.h>
#include <dlfcn.h>
#include <netinet/in.h>
#include <pthread.h>
#include <sys/epoll.h>
#include <sys/socket.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <limits>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "tests/fastdds/support/tcp_qos.hpp"

namespace {

constexpr uint16_t kClinicPort = 17461;
constexpr auto kConnectDelay = std::chrono::milliseconds(200);
std::atomic<int> g_delayed_connects{0};
std::mutex g_fds_mutex;
std::set<int> g_connecting_fds;  // sockets connecting to the listener, not yet registered for completion

}  // namespace

// Every connect() of this process (the library's asio calls it through the PLT): notes the sockets
// that connect to the listener's port.
extern "C" int connect(int fd, const struct sockaddr* addr, socklen_t len) {
  using Real = int (*)(int, const struct sockaddr*, socklen_t);
  static const auto real = reinterpret_cast<Real>(dlsym(RTLD_NEXT, "connect"));
  if (addr != nullptr && addr->sa_family == AF_INET && len >= sizeof(sockaddr_in) &&
      ntohs(reinterpret_cast<const sockaddr_in*>(addr)->sin_port) == kClinicPort) {
    std::lock_guard<std::mutex> lock(g_fds_mutex);
    g_connecting_fds.insert(fd);
  }
  return real(fd, addr, len);
}

namespace {
thread_local bool t_delay_next_lock = false;
}  // namespace

// asio's reactor waits for a connect's completion by adding EPOLLOUT to the socket's registration
// (EPOLL_CTL_MOD) on the connecting thread, right after connect(), under the descriptor's mutex
// (asio's thread cannot complete the connect before that is released): for a socket connecting to
// the listener, the thread's next lock is delayed.
extern "C" int epoll_ctl(int epfd, int op, int fd, struct epoll_event* event) {
  using Real = int (*)(int, int, int, struct epoll_event*);
  static const auto real = reinterpret_cast<Real>(dlsym(RTLD_NEXT, "epoll_ctl"));
  const int rc = real(epfd, op, fd, event);
  if (op == EPOLL_CTL_MOD && event != nullptr && (event->events & EPOLLOUT) != 0) {
    std::lock_guard<std::mutex> lock(g_fds_mutex);
    if (g_connecting_fds.erase(fd) != 0) t_delay_next_lock = true;
  }
  return rc;
}

// The creating thread's first lock after the registration above waits kConnectDelay: the time that
// thread would lose to preemption before OpenOutputChannel adds the channel's first logical port.
extern "C" int pthread_mutex_lock(pthread_mutex_t* mutex) {
  if (t_delay_next_lock) {
    t_delay_next_lock = false;
    g_delayed_connects.fetch_add(1);
    const int saved = errno;
    std::this_thread::sleep_for(kConnectDelay);
    errno = saved;
  }
  // The lock itself: glibc's timed lock with no deadline that matters (dlsym, to reach the real
  // pthread_mutex_lock, would itself lock).
  const timespec never{std::numeric_limits<time_t>::max() / 2, 0};
  return pthread_mutex_clocklock(mutex, CLOCK_MONOTONIC, &never);
}

namespace {

namespace fdds = eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::IPLocator;
using eprosima::fastrtps::rtps::Locator_t;
using eprosima::fastrtps::rtps::ParticipantDiscoveryInfo;
using Clock = std::chrono::steady_clock;

constexpr int kDomain = 46;
constexpr int kClients = 4;
// REHAB_FDDS_ROUNDS overrides the number of rounds (each about 1-2 s when every client is discovered).
const int kRounds = [] {
  const char* v = std::getenv("REHAB_FDDS_ROUNDS");
  return (v != nullptr && std::atoi(v) > 0) ? std::atoi(v) : 4;
}();
// Discovery takes well under a second here; a client the ignored bind response strands never is.
constexpr auto kDiscoveredWithin = std::chrono::seconds(10);

fdds::DomainParticipantQos tcp_qos(const std::string& name, uint16_t listening_port) {
  return rehab::fastdds_test::loopback_tcp_qos(name, listening_port, kClinicPort);
}

// The names of the participants this one discovered (on_participant_discovery, Fast DDS's threads).
class Discovered : public fdds::DomainParticipantListener {
 public:
  void on_participant_discovery(fdds::DomainParticipant*, ParticipantDiscoveryInfo&& info) override {
    if (info.status != ParticipantDiscoveryInfo::DISCOVERED_PARTICIPANT) return;
    std::lock_guard<std::mutex> lock(mutex_);
    names_.insert(info.info.m_participantName.to_string());
  }
  bool has(const std::string& name) {
    std::lock_guard<std::mutex> lock(mutex_);
    return names_.count(name) != 0;
  }

 private:
  std::mutex mutex_;
  std::set<std::string> names_;
};

struct Client {
  std::string name;
  Discovered discovered;
  fdds::DomainParticipant* participant = nullptr;
};

TEST(FastddsTcpBindResponse, TheListenerDiscoversEveryClientThatConnected) {
  auto* factory = fdds::DomainParticipantFactory::get_instance();
  Discovered clinic_discovered;
  fdds::DomainParticipant* clinic =
      factory->create_participant(kDomain, tcp_qos("clinic", kClinicPort), &clinic_discovered);
  ASSERT_NE(clinic, nullptr) << "cannot create the listening TCP participant (port " << kClinicPort << ")";

  int undiscovered = 0, deaf = 0;
  for (int round = 0; round < kRounds; ++round) {
    std::vector<std::unique_ptr<Client>> clients;
    for (int i = 0; i < kClients; ++i) {
      auto c = std::make_unique<Client>();
      c->name = "r" + std::to_string(round) + "-client-" + std::to_string(i);
      c->participant = factory->create_participant(kDomain, tcp_qos(c->name, 0), &c->discovered);
      ASSERT_NE(c->participant, nullptr) << "cannot create " << c->name;
      clients.push_back(std::move(c));
    }
    auto all_discovered = [&] {
      for (const auto& c : clients)
        if (!clinic_discovered.has(c->name) || !c->discovered.has("clinic")) return false;
      return true;
    };
    const auto start = Clock::now();
    while (Clock::now() - start < kDiscoveredWithin && !all_discovered())
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    for (const auto& c : clients) {
      if (!clinic_discovered.has(c->name)) {
        ++undiscovered;
        std::printf("%s: never discovered by the listener in %lld s\n", c->name.c_str(),
                    static_cast<long long>(kDiscoveredWithin.count()));
      }
      if (!c->discovered.has("clinic")) {
        ++deaf;
        std::printf("%s: never discovered the listener in %lld s\n", c->name.c_str(),
                    static_cast<long long>(kDiscoveredWithin.count()));
      }
    }
    for (auto& c : clients) factory->delete_participant(c->participant);
  }
  factory->delete_participant(clinic);
  std::printf("%d of %d clients never discovered by the listener, %d never discovered it; %d connects delayed\n",
              undiscovered, kRounds * kClients, deaf, g_delayed_connects.load());
  // The interposition must have reached the library's connect, else this tests nothing.
  EXPECT_GE(g_delayed_connects.load(), kRounds * kClients) << "the connects to the listener were not delayed";
  EXPECT_EQ(undiscovered, 0) << "the listener never discovered clients whose connection was established";
  EXPECT_EQ(deaf, 0) << "clients never discovered the listener";
}

}  // namespace
