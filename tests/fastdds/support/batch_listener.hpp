#pragma once
// For the TCP regression tests that stop one connection's receive thread:
// a DeviceStateBatch topic, and a reader listener that counts the valid
// samples it takes and, once armed, blocks inside the callback for `block`
// on the next one (the receive thread of the connection that sample came
// on, which then reads nothing more until the callback returns).
#include <atomic>
#include <chrono>
#include <thread>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastrtps/types/TypesBase.h>

#include "rehab/msg/state_batchPubSubTypes.h"

namespace rehab::fastdds_test {

inline eprosima::fastdds::dds::Topic* make_batch_topic(eprosima::fastdds::dds::DomainParticipant* p,
                                                       const char* name) {
  eprosima::fastdds::dds::TypeSupport type(new rehab::msg::DeviceStateBatchPubSubType());
  type.register_type(p);
  return p->create_topic(name, type.get_type_name(), eprosima::fastdds::dds::TOPIC_QOS_DEFAULT);
}

class BlockOnceListener : public eprosima::fastdds::dds::DataReaderListener {
 public:
  // block == 0: never blocks, only counts.
  explicit BlockOnceListener(std::chrono::milliseconds block) : block_(block) {}

  void on_data_available(eprosima::fastdds::dds::DataReader* reader) override {
    rehab::msg::DeviceStateBatch b;
    eprosima::fastdds::dds::SampleInfo info;
    while (reader->take_next_sample(&b, &info) == eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      received.fetch_add(1);
      if (block_.count() > 0 && armed.exchange(false)) {
        blocking.store(true);
        std::this_thread::sleep_for(block_);
        blocking.store(false);
        block_ended.store(true);
      }
    }
  }

  std::atomic<int> received{0};
  std::atomic<bool> armed{false};        // set by the test: block on the next sample
  std::atomic<bool> blocking{false};     // inside the block
  std::atomic<bool> block_ended{false};  // the block is over

 private:
  std::chrono::milliseconds block_;
};

}  // namespace rehab::fastdds_test
