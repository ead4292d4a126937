#include "inject_transport.hpp"

#include <fastdds/rtps/common/LocatorSelector.hpp>
#include <fastdds/rtps/common/LocatorSelectorEntry.hpp>
#include <fastdds/rtps/common/LocatorsIterator.hpp>
#include <fastdds/rtps/common/PortParameters.h>
#include <fastdds/rtps/network/SenderResource.h>
#include <fastdds/rtps/transport/TransportInterface.h>
#include <fastdds/rtps/transport/TransportReceiverInterface.h>
#include <fastrtps/utils/IPLocator.h>

#include <algorithm>
#include <utility>

namespace rehab::fastdds_test {

namespace frtps = eprosima::fastrtps::rtps;
namespace frt = eprosima::fastdds::rtps;
using frt::Locator;

InjectHub& InjectHub::instance() {
  // Never destroyed: participants the factory deletes at exit close their
  // channels here after every function-local static is gone.
  static auto* hub = new InjectHub();
  return *hub;
}

bool InjectHub::deliver(uint32_t port, const uint8_t* data, uint32_t size) {
  std::lock_guard lock(mutex_);
  Locator local;
  local.kind = kInjectLocatorKind;
  local.port = port;
  Locator remote;
  remote.kind = kInjectLocatorKind;
  remote.port = 1;
  bool any = false;
  // By index: a receiver may open or close channels of this recursive mutex.
  for (size_t i = 0; i < channels_.size(); ++i) {
    if (channels_[i].port == port) {
      channels_[i].receiver->OnDataReceived(data, size, local, remote);
      any = true;
    }
  }
  return any;
}

std::vector<uint32_t> InjectHub::ports() const {
  std::lock_guard lock(mutex_);
  std::vector<uint32_t> out;
  for (const Channel& c : channels_) {
    out.push_back(c.port);
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

void InjectHub::set_send_observer(SendObserver observer) {
  std::lock_guard lock(observer_mutex_);
  observer_ = std::move(observer);
}

void InjectHub::open(const void* transport, uint32_t port, frt::TransportReceiverInterface* receiver) {
  std::lock_guard lock(mutex_);
  channels_.push_back({transport, port, receiver});
}

void InjectHub::close(const void* transport, uint32_t port) {
  std::lock_guard lock(mutex_);
  std::erase_if(channels_, [&](const Channel& c) { return c.transport == transport && c.port == port; });
}

bool InjectHub::is_open(const void* transport, uint32_t port) const {
  std::lock_guard lock(mutex_);
  return std::any_of(channels_.begin(), channels_.end(),
                     [&](const Channel& c) { return c.transport == transport && c.port == port; });
}

void InjectHub::sent(const std::string& tag, uint32_t port, const uint8_t* data, uint32_t size) {
  std::lock_guard lock(observer_mutex_);
  if (observer_) {
    observer_(tag, port, data, size);
  }
}

namespace {

class InjectSender : public frtps::SenderResource {
 public:
  explicit InjectSender(std::string tag) : frtps::SenderResource(kInjectLocatorKind) {
    clean_up = [] {};
    send_lambda_ = [tag = std::move(tag)](const frtps::octet* data, uint32_t size, frt::LocatorsIterator* begin,
                                          frt::LocatorsIterator* end,
                                          const std::chrono::steady_clock::time_point&) {
      for (frt::LocatorsIterator& it = *begin; it != *end; ++it) {
        const Locator& dst = *it;
        if (dst.kind == kInjectLocatorKind) {
          InjectHub::instance().sent(tag, dst.port, data, size);
        }
      }
      return true;
    };
  }
};

class InjectTransport : public frt::TransportInterface {
 public:
  explicit InjectTransport(const InjectTransportDescriptor& descriptor)
      : frt::TransportInterface(kInjectLocatorKind), descriptor_(descriptor) {}

  ~InjectTransport() override {
    for (uint32_t port : InjectHub::instance().ports()) {
      InjectHub::instance().close(this, port);
    }
  }

  bool init(const frtps::PropertyPolicy* = nullptr) override { return true; }
  bool IsInputChannelOpen(const Locator& l) const override { return InjectHub::instance().is_open(this, l.port); }
  bool IsLocatorSupported(const Locator& l) const override { return l.kind == kInjectLocatorKind; }
  bool is_locator_allowed(const Locator& l) const override { return IsLocatorSupported(l); }
  Locator RemoteToMainLocal(const Locator& remote) const override {
    Locator local = remote;
    return local;
  }
  bool transform_remote_locator(const Locator& remote, Locator& result) const override {
    if (!IsLocatorSupported(remote)) {
      return false;
    }
    result = remote;
    return true;
  }
  bool OpenOutputChannel(frt::SendResourceList& list, const Locator& l) override {
    if (!IsLocatorSupported(l)) {
      return false;
    }
    for (const auto& s : list) {
      if (s->kind() == kInjectLocatorKind) {
        return true;
      }
    }
    list.emplace_back(new InjectSender(descriptor_.tag));
    return true;
  }
  bool OpenInputChannel(const Locator& l, frt::TransportReceiverInterface* receiver, uint32_t) override {
    if (!IsLocatorSupported(l)) {
      return false;
    }
    InjectHub::instance().open(this, l.port, receiver);
    return true;
  }
  bool CloseInputChannel(const Locator& l) override {
    InjectHub::instance().close(this, l.port);
    return true;
  }
  bool DoInputLocatorsMatch(const Locator& a, const Locator& b) const override {
    return a.kind == b.kind && a.port == b.port;
  }
  frt::LocatorList NormalizeLocator(const Locator& l) override {
    frt::LocatorList list;
    list.push_back(l);
    return list;
  }
  void select_locators(frtps::LocatorSelector& selector) const override {
    auto& entries = selector.transport_starts();
    for (size_t i = 0; i < entries.size(); ++i) {
      frtps::LocatorSelectorEntry* entry = entries[i];
      if (!entry->transport_should_process) {
        continue;
      }
      bool selected = false;
      for (size_t j = 0; j < entry->unicast.size(); ++j) {
        if (IsLocatorSupported(entry->unicast[j]) && !selector.is_selected(entry->unicast[j])) {
          entry->state.unicast.push_back(j);
          selected = true;
        }
      }
      for (size_t j = 0; !selected && j < entry->multicast.size(); ++j) {
        if (IsLocatorSupported(entry->multicast[j])) {
          entry->state.multicast.push_back(j);
          selected = true;
        }
      }
      if (selected) {
        selector.select(i);
      }
    }
  }
  bool is_local_locator(const Locator&) const override { return true; }
  frt::TransportDescriptorInterface* get_configuration() override { return &descriptor_; }
  void AddDefaultOutputLocator(frt::LocatorList&) override {}
  bool getDefaultMetatrafficMulticastLocators(frt::LocatorList& list, uint32_t port) const override {
    list.push_back(make(port, true));
    return true;
  }
  bool getDefaultMetatrafficUnicastLocators(frt::LocatorList& list, uint32_t port) const override {
    list.push_back(make(port));
    return true;
  }
  bool getDefaultUnicastLocators(frt::LocatorList& list, uint32_t port) const override {
    list.push_back(make(port));
    return true;
  }
  bool fillMetatrafficMulticastLocator(Locator& l, uint32_t port) const override {
    if (frtps::IPLocator::isAny(l)) {
      frtps::IPLocator::setIPv4(l, 239, 255, 0, 1);
    }
    return fill(l, port);
  }
  bool fillMetatrafficUnicastLocator(Locator& l, uint32_t port) const override { return fill(l, port); }
  bool fillUnicastLocator(Locator& l, uint32_t port) const override { return fill(l, port); }
  bool configureInitialPeerLocator(Locator& l, const frtps::PortParameters& params, uint32_t domain,
                                   frt::LocatorList& list) const override {
    if (l.port != 0) {
      list.push_back(l);
      return true;
    }
    for (uint32_t i = 0; i < descriptor_.maxInitialPeersRange; ++i) {
      Locator peer = l;
      peer.port = params.getUnicastPort(domain, i);
      list.push_back(peer);
    }
    return true;
  }
  uint32_t max_recv_buffer_size() const override { return descriptor_.maxMessageSize; }

 private:
  static Locator make(uint32_t port, bool multicast = false) {
    Locator l;
    l.kind = kInjectLocatorKind;
    l.port = port;
    if (multicast) {
      frtps::IPLocator::setIPv4(l, 239, 255, 0, 1);
    } else {
      frtps::IPLocator::setIPv4(l, 127, 0, 0, 1);
    }
    return l;
  }
  static bool fill(Locator& l, uint32_t port) {
    if (l.port == 0) {
      l.port = port;
    }
    if (frtps::IPLocator::isAny(l)) {
      frtps::IPLocator::setIPv4(l, 127, 0, 0, 1);
    }
    return true;
  }

  InjectTransportDescriptor descriptor_;
};

}  // namespace

InjectLoopback::InjectLoopback(InjectHub::SendObserver tap) : tap_(std::move(tap)) {
  InjectHub::instance().set_send_observer(
      [this](const std::string& tag, uint32_t port, const uint8_t* data, uint32_t size) {
        std::lock_guard lock(mutex_);
        queue_.push_back({tag, port, std::vector<uint8_t>(data, data + size)});
        cv_.notify_one();
      });
  thread_ = std::thread([this] { run(); });
}

InjectLoopback::~InjectLoopback() {
  InjectHub::instance().set_send_observer(nullptr);
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  cv_.notify_one();
  thread_.join();
}

void InjectLoopback::run() {
  std::unique_lock lock(mutex_);
  while (!stop_) {
    cv_.wait(lock, [this] { return !queue_.empty() || stop_; });
    while (!queue_.empty() && !stop_) {
      Datagram d = std::move(queue_.front());
      queue_.pop_front();
      lock.unlock();
      if (tap_) {
        tap_(d.tag, d.port, d.bytes.data(), static_cast<uint32_t>(d.bytes.size()));
      }
      InjectHub::instance().deliver(d.port, d.bytes.data(), static_cast<uint32_t>(d.bytes.size()));
      lock.lock();
    }
  }
}

InjectTransportDescriptor::InjectTransportDescriptor(uint32_t max_message_size, std::string tag_)
    : frt::TransportDescriptorInterface(max_message_size, 4), tag(std::move(tag_)) {}

frt::TransportInterface* InjectTransportDescriptor::create_transport() const { return new InjectTransport(*this); }

}  // namespace rehab::fastdds_test
