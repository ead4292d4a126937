#pragma once
// SessionStore conformance: the behaviour every SessionStore implementation
// shows (exact round trips, atomic batches, upserts that never erase,
// filters, idempotent events, read-only opening, two writers). The cases are
// in store_conformance.cpp, written once; each backend's test binary
// instantiates them:
//   test_recording (unit, also under ASan):        SQLite
//   test_recording_pg_store (label pg, a server):  PostgreSQL
#include <functional>
#include <memory>
#include <ostream>
#include <string>

#include <gtest/gtest.h>

#include "clinic/recording/store.hpp"
#include "tests/clinic/recording/test_util.hpp"

namespace rehab::recording::conformance {

// One empty site of one backend: open() gives a new connection to it each time.
class Site {
 public:
  virtual ~Site() = default;
  virtual std::unique_ptr<SessionStore> open(bool read_only, SampleFormat format) = 0;
};

struct Backend {
  std::string name;                            // test name suffix: "sqlite_blocks", "postgresql_rows", ...
  std::function<std::unique_ptr<Site>()> site;  // a fresh site per test
  SampleFormat format = SampleFormat::kBlocks;  // what its writers store
};
inline void PrintTo(const Backend& b, std::ostream* os) { *os << b.name; }
inline std::string name_of(const ::testing::TestParamInfo<Backend>& p) { return p.param.name; }

// One session of samples [from, to) with its first block.
inline WriteBatch session_batch(const std::string& device, const std::string& session, std::uint64_t from,
                                std::uint64_t to) {
  WriteBatch b;
  RecordedSession r;
  r.key = {device, session};
  r.patient_id = "P-001";
  r.started_utc_ns = test::kT0 + static_cast<std::int64_t>(from) * 1'000'000;
  r.samples_recorded = to - from;
  b.sessions.push_back(r);
  BlockRecord blk;
  blk.key = r.key;
  blk.block_index = 0;
  blk.started_utc_ns = r.started_utc_ns;
  b.blocks.push_back(blk);
  for (auto i = from; i < to; ++i) b.samples.push_back(test::sample(device, session, i));
  return b;
}

inline std::size_t count_samples(SessionStore& s, const SessionIdentity& k) {
  std::size_t n = 0;
  auto st = s.for_each_sample(k, {}, [&](const StateSample&) {
    ++n;
    return true;
  });
  EXPECT_TRUE(st) << (st ? "" : st.error().message);
  return n;
}

class Conformance : public ::testing::TestWithParam<Backend> {
 protected:
  void SetUp() override { site_ = GetParam().site(); }
  void TearDown() override { site_.reset(); }
  std::unique_ptr<SessionStore> open(bool read_only = false) { return site_->open(read_only, GetParam().format); }
  std::unique_ptr<SessionStore> open_format(SampleFormat f) { return site_->open(false, f); }

 private:
  std::unique_ptr<Site> site_;
};

}  // namespace rehab::recording::conformance
