#pragma once
// Recovery from a peer that is matched but silent, whatever the DDS library
// believes about the link.
//
// Why: with Fast DDS 2.9.1 over TCP (secure WAN, 50 homes) some homes kept
// every clinic writer matched, the clinic's heartbeat writer matched but not
// alive, and received nothing for the rest of the run, with no error in any
// log (docs/deployment.md sections 7 and 10). Nothing in the library reports
// that state, so the service watches what it receives: a matched writer that
// delivers nothing for `silence` is treated as a broken link and the
// service climbs a ladder of recoveries:
//   step 1        recreate the affected endpoints (the readers of that peer);
//   step 2, 3 ... recreate the participant (every endpoint), when the
//                 service allows it (else the endpoints again);
// with an exponential back-off between steps: silence, 2 x silence,
// 4 x silence ... capped at max_backoff. Hearing the peer again ends the
// ladder (a recovery); the next silence starts again at step 1.
//
// The ladder starts only while the peer's writer is matched (a peer that
// has gone, unmatched, is not a broken link but an absent peer). Once
// started it keeps climbing while the peer stays silent, matched or not
// (climb_unmatched, the device's choice: a recreated participant that
// matches nothing is the failure seen in the load runs, so a clinic that
// stays away is retried every max_backoff), or only while matched.
//
// Pure logic, no DDS, no clock of its own (times are CLOCK_MONOTONIC ns
// passed in). Not thread-safe: one owner thread (the service's DDS thread;
// never a listener callback, never the control loop).
#include <cstdint>

#include "device/core/result.hpp"

namespace rehab::dds {

struct SilenceLadderOptions {
  std::int64_t silence_ns = 5'000'000'000;        // matched and nothing heard this long: silent (> 0)
  std::int64_t max_backoff_ns = 60'000'000'000;   // cap of the delay between steps (>= silence_ns)
  bool participant_steps = true;                  // steps 2.. recreate the participant (else the endpoints)
  // Once climbing, go on while the peer is unmatched too (the device: a
  // recreated participant that matches nothing). False: no step while the
  // peer is unmatched, and one unmatched for a whole silence deadline ends
  // the climb, as absent (the clinic: a home that went away).
  bool climb_unmatched = true;
};

// Options checked with a message naming the bad value.
Status validate(const SilenceLadderOptions& o);

enum class RecoveryAction : std::uint8_t {
  kNone,
  kRecreateEndpoints,    // step 1 (and later steps when participant_steps is false)
  kRecreateParticipant,  // steps 2..
};

class SilenceLadder {
 public:
  explicit SilenceLadder(SilenceLadderOptions o = {}) : o_(o) {}

  // Called periodically by the owner thread. now_ns: CLOCK_MONOTONIC;
  // matched: the peer's writer is matched now; last_heard_ns: when the peer
  // was last heard (0: never). Returns the action to take now (the caller
  // takes it and reports through the accessors below).
  RecoveryAction poll(std::int64_t now_ns, bool matched, std::int64_t last_heard_ns);

  // The ladder is climbing: the peer is silent and at least one step was taken.
  bool climbing() const noexcept { return step_ > 0; }
  // Steps taken in the current climb (1 after the first action).
  std::uint32_t step() const noexcept { return step_; }
  // How long the peer has been silent at the last poll (ns; 0 when heard).
  std::int64_t silent_ns() const noexcept { return silent_ns_; }
  // The delay before the next step (ns), valid while climbing.
  std::int64_t next_delay_ns() const noexcept { return delay_ns_; }
  // True once after the poll at which a climbing ladder heard the peer again.
  bool recovered_now() const noexcept { return recovered_now_; }
  // True once after the poll at which a climb ended because the peer is unmatched (climb_unmatched false).
  bool abandoned_now() const noexcept { return abandoned_now_; }

  // Since construction.
  std::uint64_t endpoint_recreations() const noexcept { return endpoints_; }
  std::uint64_t participant_recreations() const noexcept { return participants_; }
  std::uint64_t recoveries() const noexcept { return recoveries_; }

 private:
  SilenceLadderOptions o_;
  bool in_match_ = false;              // matched at the last poll (kept while climbing)
  std::int64_t matched_since_ns_ = 0;  // the poll at which the current match began
  std::int64_t heard_ns_ = 0;          // last_heard_ns when the climb started
  std::int64_t next_ns_ = 0;           // when the next step is due
  std::int64_t delay_ns_ = 0;
  std::int64_t silent_ns_ = 0;
  std::uint32_t step_ = 0;
  bool recovered_now_ = false;
  bool abandoned_now_ = false;
  bool unmatched_ = false;               // climbing and unmatched since unmatched_since_ns_ (climb_unmatched false)
  std::int64_t unmatched_since_ns_ = 0;
  std::uint64_t endpoints_ = 0, participants_ = 0, recoveries_ = 0;
};

}  // namespace rehab::dds
