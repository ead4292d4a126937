#pragma once
// Polling waits of the Fast DDS regression tests: a condition until a limit,
// and the matched counts of a writer and a reader.
#include <chrono>
#include <thread>

#include <fastdds/dds/core/status/PublicationMatchedStatus.hpp>
#include <fastdds/dds/core/status/SubscriptionMatchedStatus.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>

namespace rehab::fastdds_test {

// Polls `done` every `step` until it holds (true) or `limit` has passed (false).
template <typename Done>
bool wait_until(Done done, std::chrono::milliseconds limit,
                std::chrono::milliseconds step = std::chrono::milliseconds(20)) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (!done()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(step);
  }
  return true;
}

// True when `w` has `n` matched readers and `r` has `n` matched writers.
inline bool pair_matched(eprosima::fastdds::dds::DataWriter* w, eprosima::fastdds::dds::DataReader* r, int n = 1) {
  eprosima::fastdds::dds::PublicationMatchedStatus pm;
  eprosima::fastdds::dds::SubscriptionMatchedStatus sm;
  w->get_publication_matched_status(pm);
  r->get_subscription_matched_status(sm);
  return pm.current_count == n && sm.current_count == n;
}

}  // namespace rehab::fastdds_test
