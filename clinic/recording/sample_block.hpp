#pragma once
// Sample blocks: how the stores keep state samples compactly. A block holds
// consecutive samples of one session (SqliteStore and PgStore write one per
// commit and session), column by column: each column is predicted from the
// previous samples (constant, first or second difference, chosen per column
// and block), the residuals are bit-packed (a width per column, the few that
// do not fit stored apart), and the whole block is zstd-compressed with a
// checksum.
//
// What is exact (README.md, "Sample blocks"):
//  - integers (sequence, cycle, times, mode, safety, fault, block,
//    repetition, overruns): always;
//  - doubles of a column whose policy is exact: bit-identical (NaN payloads,
//    infinities, -0.0, subnormals included). Values on a regular grid (encoder
//    counts) are stored as grid indices plus a correction in units in the
//    last place, so they stay exact and cost about a byte;
//  - doubles of a quantised column (a quantum 2^-e in SI units, chosen per
//    device model at or below the resolution of the sensor the value comes
//    from, sensor_policy()): stored as the nearest multiple of the quantum,
//    so they differ from the original by at most half a quantum; values
//    already on that grid, non-finite values and -0.0 stay exact.
// The quanta are written into every block: decoding never depends on the
// policy tables of the build that reads it.
//
// Thread safety: free functions without shared state; thread-safe.
// Not for the real-time path (they allocate).
#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "clinic/recording/records.hpp"
#include "device/core/result.hpp"

namespace rehab::recording {

// The double columns of a StateSample in block order: the nine axis groups
// (joint position, velocity, effort, reference, task position, velocity,
// reference, force, torque; three axes each), then the condition number.
inline constexpr std::size_t kDoubleColumns = 28;

struct ColumnPolicy {
  bool exact = true;
  // Quantised columns: the quantum is 2^-quantum_exponent (SI units), 0..52.
  int quantum_exponent = 0;
};

struct BlockPolicy {
  std::array<ColumnPolicy, kDoubleColumns> columns{};
  int zstd_level = 1;
  // A staging block: one that is decoded and merged into a bigger block
  // soon (a store's per-commit block). The same values as with staging
  // false (the same quantisation, exact columns exact), so its merge writes
  // the same bytes; encoded without searching for the smallest form (first
  // differences, one width per column, no grids): cheaper, bigger.
  bool staging = false;
};

// Every double exact (a device of unknown model, and what the tests of
// exact round trips use).
BlockPolicy lossless_policy();
// The device model's policy: joint positions exact (encoder counts), the
// other doubles quantised at or below the resolution of the sensor they come
// from (the table and its sources: sample_block.cpp and README.md).
// DeviceModel::kUnknown gives lossless_policy().
BlockPolicy sensor_policy(DeviceModel model);

// Largest difference a quantised column may have from the original: half its quantum.
double max_error(const ColumnPolicy& c) noexcept;

// Encodes 1 .. 2^20 samples in the order given (their device and session
// ids are not stored: the store keeps them with the block). Fails only for
// a count out of range or when zstd cannot allocate.
Result<std::string> encode_block(std::span<const StateSample> samples, const BlockPolicy& policy);

// Decodes a block into out (replaced), with these ids. A damaged block
// (checksum, lengths, an unknown version) is refused with an error naming
// what is wrong; nothing is appended then.
Status decode_block(std::string_view block, const DeviceKey& device, const EntityKey& session,
                    std::vector<StateSample>& out);

// The number of samples of a block (reads only its header).
Result<std::uint32_t> block_sample_count(std::string_view block);

// What the stores keep beside a block: its time and sequence bounds.
struct BlockBounds {
  std::int64_t t_first_utc_ns = 0, t_last_utc_ns = 0;  // earliest and latest sample time
  std::uint64_t first_sequence = 0, last_sequence = 0;  // smallest and largest sequence number
};
BlockBounds bounds_of(std::span<const StateSample> samples) noexcept;

// The samples of several blocks (in the order given) as one block, encoded
// with policy; `samples` receives them (scratch the caller may reuse).
// Stores merge the small blocks of one session's commits this way: a block
// of 2000 samples takes about a quarter less than forty of 50.
Result<std::string> merge_blocks(std::span<const std::string> blocks, const BlockPolicy& policy,
                                 std::vector<StateSample>& samples);

// How many sessions' blocks a store merges in one write (runs of twice the
// merge size are merged regardless): spreads the work of sessions that
// reach the size together over several commits.
inline constexpr int kMergesPerWrite = 4;

}  // namespace rehab::recording
