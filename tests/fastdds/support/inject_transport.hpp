// An in-process Fast DDS transport for tests and fuzzing: no sockets.
//
// A participant given InjectTransportDescriptor (and no built-in transports)
// opens its input channels here instead of on UDP or shared memory.
// InjectHub::deliver() then hands a datagram to the receiver of a port
// synchronously, on the calling thread: the receiver resource's
// MessageReceiver parses it exactly as one arriving from the network (the
// library's whole RTPS receive path, sockets excluded). Datagrams the
// participant sends go to the hub's send observer, if any, else nowhere.
//
// Locators are UDPv4 ones (2.9.1 asserts on locator kinds it does not know,
// ExternalLocatorsProcessor): 239.255.0.1 for the metatraffic multicast,
// 127.0.0.1 otherwise, with the port the participant computes from its
// domain and participant id (7400 + ...), so several participants of one
// process each get their own ports. Only the port routes a datagram. A
// participant with this transport must have no other UDPv4 one (set
// use_builtin_transports = false).
// Threads: deliver() may be called from any thread; it holds the hub's
// mutex while the receiver runs, so a channel cannot close under it.
#pragma once

#include <fastdds/rtps/transport/TransportDescriptorInterface.h>

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace eprosima::fastdds::rtps {
class TransportReceiverInterface;
}

namespace rehab::fastdds_test {

inline constexpr int32_t kInjectLocatorKind = 1;  // LOCATOR_KIND_UDPv4

class InjectHub {
 public:
  // tag: the sending transport's descriptor tag; port: the destination's.
  using SendObserver = std::function<void(const std::string& tag, uint32_t port, const uint8_t* data,
                                          uint32_t size)>;

  static InjectHub& instance();

  // Hands the datagram to every receiver open on `port`; false if none is.
  bool deliver(uint32_t port, const uint8_t* data, uint32_t size);
  // The ports with an open input channel, ascending.
  std::vector<uint32_t> ports() const;
  // Called for every datagram any inject transport sends (nullptr: none).
  void set_send_observer(SendObserver observer);

  // Used by the transport.
  void open(const void* transport, uint32_t port, eprosima::fastdds::rtps::TransportReceiverInterface* receiver);
  void close(const void* transport, uint32_t port);
  bool is_open(const void* transport, uint32_t port) const;
  void sent(const std::string& tag, uint32_t port, const uint8_t* data, uint32_t size);

 private:
  struct Channel {
    const void* transport;
    uint32_t port;
    eprosima::fastdds::rtps::TransportReceiverInterface* receiver;
  };
  mutable std::recursive_mutex mutex_;
  std::vector<Channel> channels_;
  std::mutex observer_mutex_;
  SendObserver observer_;
};

struct InjectTransportDescriptor : eprosima::fastdds::rtps::TransportDescriptorInterface {
  // max_message_size: the largest datagram the participant builds (smaller
  // ones make it fragment samples into DATA_FRAG).
  explicit InjectTransportDescriptor(uint32_t max_message_size = 65500, std::string tag_ = {});
  eprosima::fastdds::rtps::TransportInterface* create_transport() const override;
  uint32_t min_send_buffer_size() const override { return 0; }

  std::string tag;  // passed to the send observer
};

// Carries every datagram any inject transport sends to the receivers of its
// destination port, on a thread of its own (delivering on the sender's
// thread would re-enter the library under its locks), while it exists:
// participants of one process on the inject transport then talk as over a
// network. tap, if set, sees each datagram first (on that thread).
class InjectLoopback {
 public:
  explicit InjectLoopback(InjectHub::SendObserver tap = nullptr);
  ~InjectLoopback();
  InjectLoopback(const InjectLoopback&) = delete;
  InjectLoopback& operator=(const InjectLoopback&) = delete;

 private:
  struct Datagram {
    std::string tag;
    uint32_t port;
    std::vector<uint8_t> bytes;
  };
  void run();

  InjectHub::SendObserver tap_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<Datagram> queue_;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace rehab::fastdds_test
