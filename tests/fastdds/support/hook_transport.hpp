#pragma once
// A chaining transport for the DDS-Security regression tests of tests/fastdds
// that look at, drop, delay or add datagrams: every datagram the participant
// sends or receives goes through the test's hooks first. Hooks run on Fast
// DDS's threads (senders' and receive threads) and must be thread-safe.
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/rtps/transport/ChainingTransport.h>
#include <fastdds/rtps/transport/ChainingTransportDescriptor.h>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>

namespace rehab::fastdds_test {

using Octet = eprosima::fastrtps::rtps::octet;

struct TransportHooks {
  // Every datagram to send; false drops it (Fast DDS is told it was sent).
  std::function<bool(const Octet* buf, uint32_t size)> send;
  // Every datagram received; `deliver` hands a datagram to the participant
  // (this one, or another the hook makes). Unset: each is delivered as is.
  std::function<void(const Octet* buf, uint32_t size, const std::function<void(const Octet*, uint32_t)>& deliver)>
      receive;
};

class HookTransportDescriptor : public eprosima::fastdds::rtps::ChainingTransportDescriptor {
 public:
  HookTransportDescriptor(std::shared_ptr<eprosima::fastdds::rtps::TransportDescriptorInterface> low,
                          TransportHooks transport_hooks)
      : ChainingTransportDescriptor(std::move(low)), hooks(std::move(transport_hooks)) {}
  eprosima::fastdds::rtps::TransportInterface* create_transport() const override;

  TransportHooks hooks;
};

class HookTransport : public eprosima::fastdds::rtps::ChainingTransport {
 public:
  explicit HookTransport(const HookTransportDescriptor& d)
      : ChainingTransport(d), descriptor_(std::make_shared<HookTransportDescriptor>(d)) {}

  eprosima::fastdds::rtps::TransportDescriptorInterface* get_configuration() override { return descriptor_.get(); }

  bool send(eprosima::fastrtps::rtps::SenderResource* low, const Octet* buf, uint32_t size,
            eprosima::fastrtps::rtps::LocatorsIterator* begin, eprosima::fastrtps::rtps::LocatorsIterator* end,
            const std::chrono::steady_clock::time_point& timeout) override {
    if (descriptor_->hooks.send && !descriptor_->hooks.send(buf, size)) return true;
    return low->send(buf, size, begin, end, timeout);
  }

  void receive(eprosima::fastdds::rtps::TransportReceiverInterface* next, const Octet* buf, uint32_t size,
               const eprosima::fastrtps::rtps::Locator_t& local,
               const eprosima::fastrtps::rtps::Locator_t& remote) override {
    if (!descriptor_->hooks.receive) {
      next->OnDataReceived(buf, size, local, remote);
      return;
    }
    descriptor_->hooks.receive(buf, size, [&](const Octet* b, uint32_t n) { next->OnDataReceived(b, n, local, remote); });
  }

 private:
  std::shared_ptr<HookTransportDescriptor> descriptor_;
};

inline eprosima::fastdds::rtps::TransportInterface* HookTransportDescriptor::create_transport() const {
  return new HookTransport(*this);
}

// A participant of domain 0 on UDP over 127.0.0.1 only (no shared memory:
// the participants of one process must talk through the transport), with
// participant id `id` and, as initial peers, the metatraffic unicast ports of
// participant ids 0 .. count - 1; its datagrams go through `hooks` if given.
inline eprosima::fastdds::dds::DomainParticipantQos loopback_udp_qos(const std::string& name, int id, int count,
                                                                     const TransportHooks* hooks) {
  eprosima::fastdds::dds::DomainParticipantQos q;
  q.name(name);
  q.wire_protocol().participant_id = id;
  q.transport().use_builtin_transports = false;
  auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
  udp->interfaceWhiteList.emplace_back("127.0.0.1");
  if (hooks != nullptr) {
    q.transport().user_transports.push_back(std::make_shared<HookTransportDescriptor>(udp, *hooks));
  } else {
    q.transport().user_transports.push_back(udp);
  }
  for (int peer_id = 0; peer_id < count; ++peer_id) {
    eprosima::fastrtps::rtps::Locator_t peer;
    eprosima::fastrtps::rtps::IPLocator::setIPv4(peer, "127.0.0.1");
    peer.port = static_cast<uint32_t>(7410 + 2 * peer_id);  // domain 0: 7400 + 10 + 2 * id
    q.wire_protocol().builtin.initialPeersList.push_back(peer);
  }
  return q;
}

}  // namespace rehab::fastdds_test
