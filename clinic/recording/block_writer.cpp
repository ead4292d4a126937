// The sample-block write and merge policy shared by the session stores
// (block_writer.hpp).
#include "clinic/recording/block_writer.hpp"

#include <algorithm>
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
  struct Group {
    std::string_view device, session;
    std::vector<StateSample> samples;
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
      if (last == groups.size()) groups.push_back({dv, sv, {}});
    }
    groups[last].samples.push_back(s);
  }
  int merges = 0;
  for (const auto& g : groups) {
    const SessionIdentity key{std::string(g.device), std::string(g.session)};
    auto ref = rows.session_ref(key);
    if (!ref) return tl::unexpected(ref.error());
    if (*ref == 0) return tl::unexpected(session_not_stored(key));
    auto model = rows.model(g.device);
    if (!model) return tl::unexpected(model.error());
    // Staging blocks (sample_block.hpp): each is merged into its run's block
    // (merge_run, which encodes with the model's policy), so the search for
    // the smallest encoding, half the writer's CPU, is done once per sample.
    auto policy = sensor_policy(*model);
    policy.staging = true;
    policy.zstd_level = kStagingZstdLevel;
    auto data = encode_block(g.samples, policy);
    if (!data) return tl::unexpected(data.error());
    auto id = rows.insert(*ref, bounds_of(g.samples), g.samples.size(), *data);
    if (!id) return tl::unexpected(id.error());
    auto& run = runs_[*ref];
    run.ids.push_back(*id);
    run.samples += g.samples.size();
    if (run.device.empty()) run.device = std::string(g.device);
    // Sessions started together reach the size together: a few merges per
    // commit, so that one commit does not take all of them at once (a run
    // twice the size is merged whatever).
    if (run.samples >= 2 * block_samples_ || (run.samples >= block_samples_ && merges < kMergesPerWrite)) {
      ++merges;
      if (auto st = merge_run(*ref, rows); !st) return st;
    }
  }
  return {};
}

// The run's blocks become one (inside the batch's transaction: all or nothing).
Status BlockWriter::merge_run(std::int64_t ref, BlockRows& rows) {
  auto it = runs_.find(ref);
  if (it == runs_.end()) return {};
  Run run = std::move(it->second);
  runs_.erase(it);
  // Also a run of one block: re-encoded, so that no staging block stays.
  if (run.ids.empty()) return {};
  std::vector<std::string> blocks;
  blocks.reserve(run.ids.size());
  for (const auto id : run.ids) {
    auto data = rows.data(id);
    if (!data) return tl::unexpected(data.error());
    if (!*data) return error("merging sample blocks: block " + std::to_string(id) + " is gone");
    blocks.push_back(std::move(**data));
  }
  auto model = rows.model(run.device);
  if (!model) return tl::unexpected(model.error());
  auto merged = merge_blocks(blocks, sensor_policy(*model), merge_scratch_);
  if (!merged) return error("merging sample blocks: " + merged.error().message);
  for (const auto id : run.ids) {
    if (auto st = rows.remove(id); !st) return st;
  }
  auto id = rows.insert(ref, bounds_of(merge_scratch_), merge_scratch_.size(), *merged);
  if (!id) return tl::unexpected(id.error());
  return {};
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
