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
// next block starts later than it: every later block does too. Blocks that
// follow each other in time (the normal case) are read in place, without
// copying their samples.
class BlockStream {
 public:
  BlockStream(BlockSource& src, const TimeRange& range, const DeviceKey& device, const EntityKey& session)
      : src_(src), range_(range), device_(device), session_(session) {}

  // The next sample (valid until pop()), or null at the end.
  Result<const StateSample*> peek() {
    for (;;) {
      if (!have_next_ && !done_) {
        auto r = src_.next(next_);
        if (!r) return tl::unexpected(r.error());
        have_next_ = *r;
        done_ = !*r;
      }
      if (head_ < pending_.size() && (!have_next_ || pending_[head_].t_utc_ns < next_.t_first_utc_ns))
        return &pending_[head_];
      if (!have_next_) return nullptr;
      if (auto st = take_next(); !st) return tl::unexpected(st.error());
    }
  }
  void pop() { ++head_; }

 private:
  Status take_next() {
    have_next_ = false;
    if (auto st = decode_block(next_.data, device_, session_, decoded_); !st)
      return error(st.error().message + " (block starting at " + std::to_string(next_.t_first_utc_ns) + " ns)");
    if (decoded_.front().t_utc_ns < range_.from_utc_ns || decoded_.back().t_utc_ns > range_.to_utc_ns) {
      std::erase_if(decoded_, [&](const StateSample& s) {
        return s.t_utc_ns < range_.from_utc_ns || s.t_utc_ns > range_.to_utc_ns;
      });
    }
    if (!std::is_sorted(decoded_.begin(), decoded_.end(), before))
      std::stable_sort(decoded_.begin(), decoded_.end(), before);
    if (head_ >= pending_.size()) {
      std::swap(pending_, decoded_);
      head_ = 0;
      return {};
    }
    pending_.erase(pending_.begin(), pending_.begin() + static_cast<std::ptrdiff_t>(head_));
    head_ = 0;
    const bool in_order = decoded_.empty() || !before(decoded_.front(), pending_.back());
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
  StateSample a;
  bool have_a = false, a_done = rows == nullptr;
  for (;;) {
    if (!have_a && !a_done) {
      auto r = rows->next(a);
      if (!r) return tl::unexpected(r.error());
      have_a = *r;
      a_done = !*r;
      a.device_id = device;
      a.session_id = session;
    }
    const StateSample* b = nullptr;
    if (stream) {
      auto p = stream->peek();
      if (!p) return tl::unexpected(p.error());
      b = *p;
    }
    if (!have_a && b == nullptr) return {};
    // Rows first on a tie: what was recorded before the blocks.
    if (have_a && (b == nullptr || !before(*b, a))) {
      if (!visit(a)) return {};
      have_a = false;
    } else {
      if (!visit(*b)) return {};
      stream->pop();
    }
  }
}

}  // namespace rehab::recording::detail
