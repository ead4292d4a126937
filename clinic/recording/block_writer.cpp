// The sample-block write and merge policy shared by the session stores
// (block_writer.hpp).
#include "clinic/recording/block_writer.hpp"

#include <algorithm>
#include <span>
#include <utility>

namespace rehab::recording::detail {

Error session_not_stored(const SessionIdentity& key) {
  return Error::msg("session " + key.device_id + "/" + key.session_id + " is not in the database");
}

BlockWriter::BlockWriter(std::size_t block_samples) : block_samples_(std::max<std::size_t>(1, block_samples)) {}

void BlockWriter::set_block_samples(std::size_t block_samples) noexcept {
  block_samples_ = std::max<std::size_t>(1, block_samples);
}

Status BlockWriter::write(const std::vector<StateSample>& samples, BlockRows& rows) {
  if (samples.empty()) return {};
  // One group per session of the batch: its samples go straight to the end
  // of the session's run (kept for the merge), from where they are encoded.
  struct Group {
    std::string_view device, session;
    std::int64_t ref = 0;
    DeviceModel model = DeviceModel::kUnknown;
    Run* run = nullptr;
    std::size_t first = 0;  // its samples: run->samples[first, end)
  };
  std::vector<Group> groups;
  std::size_t last = 0;
  for (const auto& s : samples) {
    const auto dv = s.device_id.view(), sv = s.session_id.view();
    if (groups.empty() || groups[last].device != dv || groups[last].session != sv) {
      last = groups.size();
      for (std::size_t g = 0; g < groups.size(); ++g) {
        if (groups[g].device == dv && groups[g].session == sv) {
          last = g;
          break;
        }
      }
      if (last == groups.size()) {
        const SessionIdentity key{std::string(dv), std::string(sv)};
        auto ref = rows.session_ref(key);
        if (!ref) return tl::unexpected(ref.error());
        if (*ref == 0) return tl::unexpected(session_not_stored(key));
        auto model = rows.model(dv);
        if (!model) return tl::unexpected(model.error());
        auto& run = runs_[*ref];
        if (run.device.empty()) {
          run.device = std::string(dv);
          run.samples = take_buffer();
        }
        // A run that ends a failed write's samples is forgotten (forget()), so
        // what a run holds is exactly what its committed staging blocks hold.
        groups.push_back({dv, sv, *ref, *model, &run, run.samples.size()});
      }
    }
    groups[last].run->samples.push_back(s);
  }
  int merges = 0;
  for (const auto& g : groups) {
    // Staging blocks (sample_block.hpp): each is merged into its run's block
    // (merge_run, which encodes with the model's policy), so the search for
    // the smallest encoding, half the writer's CPU, is done once per sample.
    auto policy = sensor_policy(g.model);
    policy.staging = true;
    policy.zstd_level = kStagingZstdLevel;
    Run& run = *g.run;
    const auto part = std::span<const StateSample>(run.samples).subspan(g.first);
    auto data = encode_block(part, policy);
    if (!data) return tl::unexpected(data.error());
    auto id = rows.insert(g.ref, bounds_of(part), part.size(), *data);
    if (!id) return tl::unexpected(id.error());
    run.ids.push_back(*id);
    // Sessions started together reach the size together: a few merges per
    // commit, so that one commit does not take all of them at once (a run
    // twice the size is merged whatever).
    const std::size_t n = run.samples.size();
    if (n >= 2 * block_samples_ || (n >= block_samples_ && merges < kMergesPerWrite)) {
      ++merges;
      if (auto st = merge_run(g.ref, rows); !st) return st;
    }
  }
  return {};
}

// The run's blocks become one (inside the batch's transaction: all or
// nothing), encoded from the samples this writer put into them: the bytes
// merge_blocks() makes of the staging blocks (test_sample_block), without
// reading and decoding them again (a fifth of the writer's CPU).
Status BlockWriter::merge_run(std::int64_t ref, BlockRows& rows) {
  auto it = runs_.find(ref);
  if (it == runs_.end()) return {};
  Run run = std::move(it->second);
  runs_.erase(it);
  // Also a run of one block: re-encoded, so that no staging block stays.
  if (run.ids.empty()) return {};
  auto model = rows.model(run.device);
  if (!model) return tl::unexpected(model.error());
  auto merged = encode_block(run.samples, sensor_policy(*model));
  if (!merged) return error("merging sample blocks: " + merged.error().message);
  for (const auto id : run.ids) {
    if (auto st = rows.remove(id); !st) return st;
  }
  auto id = rows.insert(ref, bounds_of(run.samples), run.samples.size(), *merged);
  if (!id) return tl::unexpected(id.error());
  give_back(std::move(run.samples));
  return {};
}

// A run's buffer holds block_samples samples and a few commits more (0.8 MB at
// 2000): allocated once and reused, since growing one and freeing it at every
// merge cost the writer more than encoding (page faults of fresh mappings).
std::vector<StateSample> BlockWriter::take_buffer() {
  std::vector<StateSample> v;
  if (!spare_.empty()) {
    v = std::move(spare_.back());
    spare_.pop_back();
  }
  v.clear();
  v.reserve(block_samples_ + block_samples_ / 16);
  return v;
}

void BlockWriter::give_back(std::vector<StateSample>&& v) {
  if (spare_.size() >= kSpareBuffers) return;
  v.clear();
  spare_.push_back(std::move(v));
}

Status BlockWriter::merge_ended(const WriteBatch& batch, BlockRows& rows) {
  for (const auto& s : batch.sessions) {
    if (s.end_reason == EndReason::kOpen && s.ended_utc_ns == 0) continue;
    auto ref = rows.session_ref(s.key);
    if (!ref) return tl::unexpected(ref.error());
    if (*ref != 0) {
      if (auto st = merge_run(*ref, rows); !st) return st;
    }
  }
  return {};
}

}  // namespace rehab::recording::detail
