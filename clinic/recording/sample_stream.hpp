#pragma once
// A session's samples read from both storage formats at once, in
// (t_utc_ns, sequence) order: sample blocks (sample_block.hpp, what the
// stores write) and the per-sample rows of databases recorded before them.
// SqliteStore and PgStore supply the two sources; the ordering is here.
//
// Memory: the decoded block being read plus the samples of blocks that
// overlap it in time (none when a device's clock runs forward).
// Thread safety: one instance per read, on the reading thread.
#include <cstdint>
#include <functional>
#include <string>

#include "clinic/recording/records.hpp"
#include "clinic/recording/store.hpp"
#include "device/core/result.hpp"

namespace rehab::recording::detail {

struct StoredBlock {
  std::int64_t t_first_utc_ns = 0;  // the earliest sample time in the block
  std::string data;
};

// Rows in (t_utc_ns, sequence) order, already limited to the range.
class RowSource {
 public:
  virtual ~RowSource() = default;
  virtual Result<bool> next(StateSample& out) = 0;  // false: no more
};

// Blocks in order of t_first_utc_ns that may hold samples of the range.
class BlockSource {
 public:
  virtual ~BlockSource() = default;
  virtual Result<bool> next(StoredBlock& out) = 0;  // false: no more
};

// Visits the samples of both sources (either may be null) within range, in
// (t_utc_ns, sequence) order; visit returns false to stop. A damaged block is
// an error naming its time; the samples visited before it stay visited.
Status merge_samples(RowSource* rows, BlockSource* blocks, const TimeRange& range, const DeviceKey& device,
                     const EntityKey& session, const std::function<bool(const StateSample&)>& visit);

}  // namespace rehab::recording::detail
