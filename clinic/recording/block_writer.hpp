#pragma once
// Internal to the session stores (SqliteStore, PgStore; included by their
// .cpp files only): how a batch's samples become sample blocks and when a
// session's small blocks are merged into one. The policy lives here once;
// each store supplies the few row operations (BlockRows) on its own
// connection, inside the batch's transaction.
//
// Thread safety: one writer per store connection, used by its writing thread.
#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "clinic/recording/sample_block.hpp"
#include "clinic/recording/store.hpp"

namespace rehab::recording::detail {

// The error of a row that names a session the database does not hold.
Error session_not_stored(const SessionIdentity& key);

// What a store does with its sample_blocks rows, and the lookups the policy
// needs. Calls happen inside the batch's transaction; a store whose client
// library throws may let the exception through to its write().
class BlockRows {
 public:
  virtual ~BlockRows() = default;
  // sessions.id of a key; 0 when the session is not stored.
  virtual Result<std::int64_t> session_ref(const SessionIdentity& key) = 0;
  // The device's stored model (kUnknown when none), which picks the block policy.
  virtual Result<DeviceModel> model(std::string_view device_id) = 0;
  // Inserts a block of `samples` samples; returns its id.
  virtual Result<std::int64_t> insert(std::int64_t ref, const BlockBounds& bounds, std::size_t samples,
                                      const std::string& data) = 0;
  // A block's data; nullopt when no block has this id.
  virtual Result<std::optional<std::string>> data(std::int64_t id) = 0;
  virtual Status remove(std::int64_t id) = 0;
};

// zstd's level for staging blocks: one of its fast levels (they are
// decoded again within seconds).
inline constexpr int kStagingZstdLevel = -5;

class BlockWriter {
 public:
  // A session's blocks are merged into one once they hold block_samples
  // samples (at least 1), and at the session's end.
  explicit BlockWriter(std::size_t block_samples = 2000);
  void set_block_samples(std::size_t block_samples) noexcept;

  // One block per session of the batch, in the order the samples came;
  // merges the runs that reached the size (a few per write, kMergesPerWrite).
  Status write(const std::vector<StateSample>& samples, BlockRows& rows);
  // Merges the runs of the sessions this batch ended.
  Status merge_ended(const WriteBatch& batch, BlockRows& rows);
  // After a rolled-back transaction: the blocks of the runs stay as committed
  // (their small blocks are then never merged).
  void forget() noexcept { runs_.clear(); }

 private:
  // The small blocks this connection wrote for one session since its last merge.
  struct Run {
    std::vector<std::int64_t> ids;
    std::size_t samples = 0;
    std::string device;
  };
  Status merge_run(std::int64_t ref, BlockRows& rows);

  std::map<std::int64_t, Run> runs_;  // by session ref
  std::size_t block_samples_;
  std::vector<StateSample> merge_scratch_;
};

}  // namespace rehab::recording::detail
