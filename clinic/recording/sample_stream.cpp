#include "clinic/recording/sample_stream.hpp"

#include <algorithm>
#include <optional>
#include <vector>

#include "clinic/recording/sample_block.hpp"

namespace rehab::recording::detail {

namespace {

bool before(const StateSample& a, const StateSample& b) {
  return a.t_utc_ns != b.t_utc_ns ? a.t_utc_ns < b.t_utc_ns : a.sequence < b.sequence;
}

// Samples of the blocks in time order. A sample can be handed out once the
// next block starts later than it: every later block does too.
class BlockStream {
 public:
  BlockStream(BlockSource& src, const TimeRange& range, const DeviceKey& device, const EntityKey& session)
      : src_(src), range_(range), device_(device), session_(session) {}

  Result<bool> next(StateSample& out) {
    for (;;) {
      if (!have_next_ && !done_) {
        auto r = src_.next(next_);
        if (!r) return tl::unexpected(r.error());
        have_next_ = *r;
        done_ = !*r;
      }
      if (head_ < pending_.size() && (!have_next_ || pending_[head_].t_utc_ns < next_.t_first_utc_ns)) {
        out = pending_[head_++];
        return true;
      }
      if (!have_next_) return false;
      if (auto st = take_next(); !st) return tl::unexpected(st.error());
    }
  }

 private:
  Status take_next() {
    have_next_ = false;
    if (auto st = decode_block(next_.data, device_, session_, decoded_); !st)
      return error(st.error().message + " (block starting at " + std::to_string(next_.t_first_utc_ns) + " ns)");
    std::erase_if(decoded_, [&](const StateSample& s) {
      return s.t_utc_ns < range_.from_utc_ns || s.t_utc_ns > range_.to_utc_ns;
    });
    if (!std::is_sorted(decoded_.begin(), decoded_.end(), before))
      std::stable_sort(decoded_.begin(), decoded_.end(), before);
    pending_.erase(pending_.begin(), pending_.begin() + static_cast<std::ptrdiff_t>(head_));
    head_ = 0;
    const bool in_order = pending_.empty() || decoded_.empty() || !before(decoded_.front(), pending_.back());
    const auto mid = static_cast<std::ptrdiff_t>(pending_.size());
    pending_.insert(pending_.end(), decoded_.begin(), decoded_.end());
    if (!in_order) std::inplace_merge(pending_.begin(), pending_.begin() + mid, pending_.end(), before);
    return {};
  }

  BlockSource& src_;
  TimeRange range_;
  DeviceKey device_;
  EntityKey session_;
  StoredBlock next_;
  bool have_next_ = false, done_ = false;
  std::vector<StateSample> pending_, decoded_;
  std::size_t head_ = 0;
};

}  // namespace

Status merge_samples(RowSource* rows, BlockSource* blocks, const TimeRange& range, const DeviceKey& device,
                     const EntityKey& session, const std::function<bool(const StateSample&)>& visit) {
  std::optional<BlockStream> stream;
  if (blocks) stream.emplace(*blocks, range, device, session);
  StateSample a, b;
  bool have_a = false, have_b = false, a_done = rows == nullptr, b_done = blocks == nullptr;
  for (;;) {
    if (!have_a && !a_done) {
      auto r = rows->next(a);
      if (!r) return tl::unexpected(r.error());
      have_a = *r;
      a_done = !*r;
      a.device_id = device;
      a.session_id = session;
    }
    if (!have_b && !b_done) {
      auto r = stream->next(b);
      if (!r) return tl::unexpected(r.error());
      have_b = *r;
      b_done = !*r;
    }
    if (!have_a && !have_b) return {};
    // Rows first on a tie: what was recorded before the blocks.
    const bool take_a = have_a && (!have_b || !before(b, a));
    if (!visit(take_a ? a : b)) return {};
    (take_a ? have_a : have_b) = false;
  }
}

}  // namespace rehab::recording::detail
