// A Fast DDS participant on the in-process inject transport
// (inject_transport.hpp), with one reliable writer and one reliable reader of
// raw-byte samples on the topic "rehab/fuzz": what the RTPS fuzz target and
// the malformed-message tests feed datagrams to, and what captures the seed
// corpus. Everything about it that a datagram must name is fixed (GUID
// prefix, participant id, so the ports and entity ids), so messages built
// or captured for one rig are understood by another.
#pragma once

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace rehab::fastdds_test {

// The GUID prefixes of the two rigs of the seed capture: the "target" (the
// one the fuzz target and the tests build) and the "peer" whose traffic to it
// the seeds are.
inline constexpr std::array<uint8_t, 12> kTargetPrefix{0x01, 0x0f, 0x52, 0x48, 0x4c, 0x4b, 0, 0, 0, 0, 0, 1};
inline constexpr std::array<uint8_t, 12> kPeerPrefix{0x01, 0x0f, 0x52, 0x48, 0x4c, 0x4b, 0, 0, 0, 0, 0, 2};
inline constexpr uint32_t kMetatrafficMulticastPort = 7400;  // domain 0
inline constexpr uint32_t kTargetMetatrafficPort = 7410;     // participant id 0
inline constexpr uint32_t kTargetUserPort = 7411;

struct RtpsRig {
  eprosima::fastdds::dds::DomainParticipant* participant = nullptr;
  eprosima::fastdds::dds::Topic* topic = nullptr;
  eprosima::fastdds::dds::Publisher* publisher = nullptr;
  eprosima::fastdds::dds::Subscriber* subscriber = nullptr;
  eprosima::fastdds::dds::DataWriter* writer = nullptr;
  eprosima::fastdds::dds::DataReader* reader = nullptr;

  // participant_id 0 with kTargetPrefix is the target; max_message_size
  // below a sample's size makes the writer send DATA_FRAG. Throws
  // std::runtime_error when Fast DDS refuses an entity.
  RtpsRig(const std::array<uint8_t, 12>& prefix, uint32_t participant_id, const std::string& tag,
          uint32_t max_message_size = 65500);
  ~RtpsRig();
  RtpsRig(const RtpsRig&) = delete;
  RtpsRig& operator=(const RtpsRig&) = delete;

  // Writes one sample of these bytes (false if the writer refused it).
  bool write(const std::vector<uint8_t>& bytes);
  // Takes every sample the reader holds; the count of those of other
  // participants (its own writer's samples reach its reader too).
  size_t take_all();
};

// Silences Fast DDS's log (a fuzzer's inputs make it warn at every one).
void silence_fastdds_log();

}  // namespace rehab::fastdds_test
