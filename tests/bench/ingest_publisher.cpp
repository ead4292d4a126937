// bench_recorder_ingest's publisher processes: N simulated devices'
// DataWriters, their session events and 1 kHz state (ingest_common.hpp).
#include <poll.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "device/dds/dds.hpp"
#include "device/service/state_batcher.hpp"
#include "state_batchPubSubTypes.h"
#include "tests/bench/ingest_common.hpp"

namespace rehab::bench::ingest {

using namespace std::chrono_literals;

int publisher_main(int first, int count, double seconds, int batch) {
  // Before any DDS entity: the recorder's match wait does not include this.
  Traces traces;
  traces.spindle = bench::simulate_session(hardware::DeviceModel::kSpindle, 30.0, 11);
  traces.ulrr = bench::simulate_session(hardware::DeviceModel::kUlrr, 30.0, 12);
  if (traces.spindle.empty() || traces.ulrr.empty()) {
    std::fprintf(stderr, "publisher: the simulation produced no samples\n");
    return 5;
  }
  rehab::dds::ParticipantOptions po;
  po.name = "bench-publisher-" + std::to_string(first);
  auto part = rehab::dds::Participant::create(po);
  if (!part) {
    std::fprintf(stderr, "publisher: %s\n", part.error().message.c_str());
    return 5;
  }
  // As rehab-device: every writer of a device in its own partition
  // "device/<id>" (the recorder reads "device/*" and keeps a sample only
  // when its device id is its writer's partition), so each simulated device
  // has its own info, event and state writers.
  std::vector<std::unique_ptr<rehab::dds::Writer<msg::DeviceInfoPubSubType>>> info_w;
  std::vector<std::unique_ptr<rehab::dds::Writer<msg::SessionEventPubSubType>>> event_w;
  for (int d = 0; d < count; ++d) {
    const rehab::dds::EndpointOptions own{.partitions = {rehab::dds::partition::device(device_name(first + d))}};
    auto iw = (*part)->writer<msg::DeviceInfoPubSubType>(rehab::dds::topic::kDeviceInfo, "device_info", own);
    auto ew = (*part)->writer<msg::SessionEventPubSubType>(rehab::dds::topic::kSessionEvent, "session_event", own);
    if (!iw || !ew) {
      std::fprintf(stderr, "publisher: %s\n", !iw ? iw.error().message.c_str() : ew.error().message.c_str());
      return 5;
    }
    info_w.push_back(std::move(*iw));
    event_w.push_back(std::move(*ew));
  }
  std::vector<std::unique_ptr<rehab::dds::Writer<msg::DeviceStatePubSubType>>> state_w;
  std::vector<std::unique_ptr<rehab::dds::Writer<msg::DeviceStateBatchPubSubType>>> batch_w;
  std::vector<device::StateBatcher> batchers;
  for (int d = 0; d < count; ++d) {
    const rehab::dds::EndpointOptions own{.partitions = {rehab::dds::partition::device(device_name(first + d))}};
    if (batch == 1) {
      auto w = (*part)->writer<msg::DeviceStatePubSubType>(rehab::dds::topic::kDeviceState, "device_state", own);
      if (!w) {
        std::fprintf(stderr, "publisher: %s\n", w.error().message.c_str());
        return 5;
      }
      state_w.push_back(std::move(*w));
      continue;
    }
    auto w = (*part)->writer<msg::DeviceStateBatchPubSubType>(rehab::dds::topic::kDeviceStateBatch, "device_state_batch",
                                                              own);
    auto b = device::StateBatcher::create(device_name(first + d), model_of(first + d),
                                          device::StateBatchOptions{static_cast<std::size_t>(batch)});  // rehab-device's age limit
    if (!w || !b) {
      std::fprintf(stderr, "publisher: %s\n", !w ? w.error().message.c_str() : b.error().message.c_str());
      return 5;
    }
    batch_w.push_back(std::move(*w));
    batchers.push_back(std::move(*b));
  }
  const auto match_deadline = clk::now() + 60s;
  auto remaining = [&] { return std::chrono::duration_cast<std::chrono::milliseconds>(match_deadline - clk::now()); };
  for (int d = 0; d < count; ++d) {
    const auto k = static_cast<std::size_t>(d);
    if (!info_w[k]->wait_matched(1, remaining()) || !event_w[k]->wait_matched(1, remaining())) {
      std::fprintf(stderr, "publisher: the recorder's info / event readers did not match in 60 s\n");
      return 6;
    }
  }
  for (auto& w : state_w) {
    if (!w->wait_matched(1, remaining())) {
      std::fprintf(stderr, "publisher: a device_state writer did not match the recorder in 60 s\n");
      return 6;
    }
  }
  for (auto& w : batch_w) {
    if (!w->wait_matched(1, remaining())) {
      std::fprintf(stderr, "publisher: a device_state_batch writer did not match the recorder in 60 s\n");
      return 6;
    }
  }
  std::printf("READY\n");
  std::fflush(stdout);
  char go = 0;
  if (read(STDIN_FILENO, &go, 1) != 1) return 7;

  std::uint64_t ev_seq = 1;
  for (int d = 0; d < count; ++d) {
    msg::DeviceInfo info;
    info.device_id(device_name(first + d));
    info.model(model_of(first + d));
    info.serial("bench");
    info.hardware_backend("sim");
    info.control_rate_hz(1000.0);
    info.state_rate_hz(1000.0);
    const auto k = static_cast<std::size_t>(d);
    info_w[k]->write(info);
    event_w[k]->write(session_event(first + d, msg::SESSION_EVENT_START, ev_seq++, 0));
    event_w[k]->write(session_event(first + d, msg::SESSION_EVENT_BLOCK_START, ev_seq++, 1));
  }
  std::vector<msg::DeviceState> states(static_cast<std::size_t>(count));
  for (int d = 0; d < count; ++d) {
    auto& s = states[static_cast<std::size_t>(d)];
    s.device_id(device_name(first + d));
    s.session_id(session_name(first + d));
    s.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
    s.safety(msg::SAFETY_OK);
    s.active_fault(msg::FAULT_NONE);
  }

  const auto ticks = static_cast<std::uint64_t>(std::llround(seconds * 1000.0));
  std::uint64_t published = 0, failed = 0, skipped_ticks = 0, late_ticks = 0;
  double max_late_ms = 0;
  const double c0 = self_cpu_s();
  const auto t0 = clk::now();
  const std::int64_t mono_t0 = mono_now_ns();
  auto next = t0;
  std::uint64_t seq = 0;
  std::uint64_t messages = 0;
  control::StateSample sample;
  std::vector<std::string> sessions;
  for (int d = 0; d < count; ++d) sessions.push_back(session_name(first + d));
  // A batch counts as published sample by sample when write() accepted it.
  std::size_t emitting = 0;  // the device whose batcher is emitting
  auto emit = [&](const msg::DeviceStateBatch& b) {
    ++messages;
    if (batch_w[emitting]->write(b)) {
      published += b.samples().size();
    } else {
      failed += b.samples().size();
    }
  };
  for (std::uint64_t tick = 0; tick < ticks; ++tick) {
    // Like a device's loop, a late tick is caught up (the samples are sent
    // in a burst) unless the publisher is more than 200 ms behind: then the
    // ticks are skipped (counted: this machine could not generate the load).
    const auto now = clk::now();
    const double late_ms = std::chrono::duration<double, std::milli>(now - next).count();
    max_late_ms = std::max(max_late_ms, late_ms);
    if (late_ms > 1.0) ++late_ticks;
    if (late_ms > 200.0) {
      const auto skip = static_cast<std::uint64_t>(late_ms);
      skipped_ticks += std::min(skip, ticks - tick);
      tick += skip;
      next += std::chrono::milliseconds(skip);
      if (tick >= ticks) break;
    }
    ++seq;  // one sequence number per tick and device: a skipped tick is not a lost sample
    for (int d = 0; d < count; ++d) {
      const auto k = static_cast<std::size_t>(d);
      auto& s = states[k];
      fill_sample(sample, traces, seq, first + d, mono_t0 + static_cast<std::int64_t>(tick) * 1'000'000);
      if (batch == 1) {
        device::to_device_state(sample, s);
        ++messages;
        if (state_w[k]->write(s)) {
          ++published;
        } else {
          ++failed;
        }
        continue;
      }
      emitting = k;
      batchers[k].add(sample, sessions[k], emit);
      (void)batchers[k].flush_due(mono_now_ns(), emit);
    }
    next += 1ms;
    std::this_thread::sleep_until(next);
  }
  for (std::size_t k = 0; k < batchers.size(); ++k) {  // the partial batches
    emitting = k;
    (void)batchers[k].flush(emit);
  }
  const double wall = seconds_since(t0), cpu = self_cpu_s() - c0;
  for (int d = 0; d < count; ++d) {
    event_w[static_cast<std::size_t>(d)]->write(session_event(first + d, msg::SESSION_EVENT_BLOCK_END, ev_seq++, seq));
    event_w[static_cast<std::size_t>(d)]->write(session_event(first + d, msg::SESSION_EVENT_STOP, ev_seq++, seq));
  }
  // Reliable delivery of the tail before the writers go away: 10 s for all
  // writers together (an overloaded reader would otherwise hold each for 10 s).
  std::uint64_t unacked_writers = 0;
  const auto ack_deadline = clk::now() + 10s;
  auto ack_wait = [&](auto& w) {
    const auto left = std::max<long long>(
        0, std::chrono::duration_cast<std::chrono::milliseconds>(ack_deadline - clk::now()).count());
    return w->native()->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(
               static_cast<int32_t>(left / 1000), static_cast<uint32_t>((left % 1000) * 1'000'000))) ==
           eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK;
  };
  for (auto& w : event_w) (void)ack_wait(w);  // the STOP events first: they close the sessions
  for (auto& w : state_w) unacked_writers += ack_wait(w) ? 0 : 1;
  for (auto& w : batch_w) unacked_writers += ack_wait(w) ? 0 : 1;
  std::printf("RESULT published=%llu failed=%llu messages=%llu skipped_ticks=%llu late_ticks=%llu max_late_ms=%.1f "
              "cpu_s=%.3f wall_s=%.3f unacked_writers=%llu\n",
              static_cast<unsigned long long>(published), static_cast<unsigned long long>(failed),
              static_cast<unsigned long long>(messages),
              static_cast<unsigned long long>(skipped_ticks), static_cast<unsigned long long>(late_ticks), max_late_ms,
              cpu, wall, static_cast<unsigned long long>(unacked_writers));
  std::fflush(stdout);
  return 0;
}


}  // namespace rehab::bench::ingest
