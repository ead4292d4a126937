// fastdds_deadlock_reader: the remote side of test_fastdds_writer_deadlock.
// One participant (profile rehab_local) that creates a DeviceState reader
// (profile device_state), takes what arrives for a random 10-100 ms, deletes
// the reader and creates it again, until SIGTERM (then it deletes its
// participant: the writer sees the participant go at once) or SIGKILL (the
// writer sees it go at the lease's end). Each deleted reader is a
// matched_reader_remove on the writer's side, run by a receive thread.
//   fastdds_deadlock_reader PROFILES_XML DOMAIN TOPIC SEED
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastrtps/types/TypesBase.h>

#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <thread>

#include "rehab/msg/devicePubSubTypes.h"

namespace fdds = eprosima::fastdds::dds;

namespace {

std::atomic<bool> g_stop{false};

void on_term(int) {
  g_stop.store(true);
}

class TakeAll : public fdds::DataReaderListener {
 public:
  void on_data_available(fdds::DataReader* reader) override {
    rehab::msg::DeviceState sample;
    fdds::SampleInfo info;
    while (reader->take_next_sample(&sample, &info) == eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) {
    }
  }
};

}  // namespace

int main(int argc, char** argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: %s PROFILES_XML DOMAIN TOPIC SEED\n", argv[0]);
    return 2;
  }
  // The test pins itself (and so, by inheritance, this process) to one CPU;
  // the readers run on every CPU so that only the writer's threads share one.
  cpu_set_t all;
  CPU_ZERO(&all);
  const long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
  for (long c = 0; c < ncpu; ++c) CPU_SET(static_cast<int>(c), &all);
  sched_setaffinity(0, sizeof all, &all);

  std::signal(SIGTERM, on_term);
  const std::string profiles = argv[1];
  const auto domain = static_cast<fdds::DomainId_t>(std::atoi(argv[2]));
  const std::string topic_name = argv[3];
  std::mt19937 rng(static_cast<std::mt19937::result_type>(std::strtoul(argv[4], nullptr, 10)));
  // REHAB_FDDS_HOLD_MS: the longest a reader lives (test_writer_deadlock.cpp).
  const char* hold_env = std::getenv("REHAB_FDDS_HOLD_MS");
  const int hold_max = hold_env != nullptr && std::atoi(hold_env) > 10 ? std::atoi(hold_env) : 100;
  std::uniform_int_distribution<int> hold_ms(10, hold_max);
  std::uniform_int_distribution<int> after_stop_ms(0, 30);

  auto* factory = fdds::DomainParticipantFactory::get_instance();
  if (factory->load_XML_profiles_file(profiles) != eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) {
    std::fprintf(stderr, "deadlock_reader: cannot load %s\n", profiles.c_str());
    return 1;
  }
  fdds::DomainParticipant* participant = factory->create_participant_with_profile(domain, "rehab_local");
  if (participant == nullptr) {
    std::fprintf(stderr, "deadlock_reader: no participant\n");
    return 1;
  }
  fdds::TypeSupport type(new rehab::msg::DeviceStatePubSubType());
  type.register_type(participant);
  fdds::Topic* topic = participant->create_topic(topic_name, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  fdds::Subscriber* subscriber = participant->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
  if (topic == nullptr || subscriber == nullptr) {
    std::fprintf(stderr, "deadlock_reader: no topic or subscriber\n");
    return 1;
  }
  TakeAll listener;
  while (!g_stop.load()) {
    fdds::DataReader* reader = subscriber->create_datareader_with_profile(topic, "device_state", &listener);
    if (reader == nullptr) {
      std::fprintf(stderr, "deadlock_reader: no reader\n");
      return 1;
    }
    // After a SIGSTOP (a step that overslept), the reader is deleted 0-30 ms
    // after the process runs again: by then it has asked for the repairs of
    // what it missed, and the writer's flow controller is sending them.
    auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(hold_ms(rng));
    while (!g_stop.load() && std::chrono::steady_clock::now() < until) {
      const auto step = std::min(until, std::chrono::steady_clock::now() + std::chrono::milliseconds(20));
      std::this_thread::sleep_until(step);
      const auto now = std::chrono::steady_clock::now();
      if (now - step > std::chrono::milliseconds(40)) until = now + std::chrono::milliseconds(after_stop_ms(rng));
    }
    subscriber->delete_datareader(reader);
  }
  participant->delete_contained_entities();
  factory->delete_participant(participant);
  return 0;
}
