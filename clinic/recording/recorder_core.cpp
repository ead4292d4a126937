#include "clinic/recording/recorder_core.hpp"

#include <algorithm>
#include <limits>
#include <utility>

namespace rehab::recording {

RecorderCore::Device& RecorderCore::device(const std::string& id) {
  auto [it, inserted] = devices_.try_emplace(id);
  Device& d = it->second;
  if (!d.loaded) {
    d.loaded = true;
    // Continue the device's numbering from what is stored, so samples lost
    // while the recorder was down show up as a gap.
    if (auto last = store_.progress(id); !last) {
      ++counters_.store_errors;
      held_.try_emplace(id);  // its records wait for the store (prepare_batch)
    } else if (*last) {
      d.gaps.resume_after((*last)->last_sequence);
      d.last_t_utc_ns = (*last)->last_seen_utc_ns;  // the outage's gap starts at the last stored sample
      d.resumed = true;
      d.stored_sequence = (*last)->last_sequence;
      d.stored_t_utc_ns = (*last)->last_seen_utc_ns;
    }
  }
  return d;
}

RecorderCore::Session* RecorderCore::session(const SessionIdentity& key, std::int64_t t_utc_ns, bool create) {
  if (auto it = sessions_.find(key); it != sessions_.end()) return &it->second;
  if (closed_.count(key)) return nullptr;
  auto stored = store_.session(key);
  if (!stored) ++counters_.store_errors;  // treated as new; the store's upserts never shrink what it has
  if (stored && *stored) {
    if ((*stored)->record.ended_utc_ns != 0) {
      if (closed_.size() > 4096) closed_.clear();  // a cache, not state: bounded
      closed_.insert(key);
      return nullptr;
    }
    Session s;
    s.record = (*stored)->record;
    if (auto blocks = store_.blocks(key); blocks) {
      for (const auto& b : *blocks) {
        s.known_blocks.insert(b.block_index);
        if (b.ended_utc_ns == 0) s.blocks.emplace(b.block_index, b);
      }
    } else {
      ++counters_.store_errors;
    }
    s.dirty = true;
    ++counters_.sessions_resumed;
    auto& ref = sessions_.emplace(key, std::move(s)).first->second;
    std::string why = "recorder restarted";
    if (auto a = adopted_.find(key.device_id); a != adopted_.end()) {
      why = std::move(a->second);
      adopted_.erase(a);
    }
    note(key, EventKind::kRecorderResumed, t_utc_ns, ref.record.last_sequence,
         why + "; session continued after sequence " + std::to_string(ref.record.last_sequence));
    return &ref;
  }
  if (!create) return nullptr;
  Session s;
  s.record.key = key;
  s.record.started_utc_ns = t_utc_ns;
  s.dirty = true;
  return &sessions_.emplace(key, std::move(s)).first->second;
}

BlockRecord& RecorderCore::block(Session& s, std::uint32_t index, std::int64_t t_utc_ns, std::int32_t mode) {
  auto [it, inserted] = s.blocks.try_emplace(index);
  if (inserted) {
    it->second.key = s.record.key;
    it->second.block_index = index;
    it->second.started_utc_ns = t_utc_ns;
    it->second.mode = mode;
    s.known_blocks.insert(index);
  }
  s.dirty = true;
  return it->second;
}

void RecorderCore::note(const SessionIdentity& key, EventKind kind, std::int64_t t_utc_ns, std::uint64_t seq,
                        std::string detail) {
  SessionEventRecord e;
  e.device_id = key.device_id;
  e.session_id = key.session_id;
  e.t_utc_ns = t_utc_ns;
  e.kind = kind;
  e.state_sequence = seq;
  e.detail = std::move(detail);
  batch_.events.push_back(std::move(e));
}

void RecorderCore::record_gap(const std::string& device_id, Session* ss, const std::string& session_id,
                              std::uint64_t first_missing, std::uint64_t count, std::int64_t before_utc_ns,
                              std::int64_t after_utc_ns) {
  GapRecord g;
  g.device_id = device_id;
  g.session_id = session_id;
  g.first_missing = first_missing;
  g.count = count;
  g.before_utc_ns = before_utc_ns;
  g.after_utc_ns = after_utc_ns;
  batch_.gaps.push_back(std::move(g));
  ++counters_.gaps;
  counters_.samples_lost += count;
  if (ss) {
    ss->record.samples_lost += count;
    ++ss->record.gaps;
    ss->dirty = true;
  }
}

void RecorderCore::leading_gap(Session& s, const SessionIdentity& key) {
  s.first_unanchored = false;
  const std::uint64_t first = s.record.first_sequence;
  if (first <= s.start_sequence + 1) return;
  record_gap(key.device_id, &s, key.session_id, s.start_sequence + 1, first - s.start_sequence - 1, s.start_utc_ns,
             s.first_sample_utc_ns);
}

// Only when nothing after the session's last published sample arrived: if
// the device's stream went past it, a loss showed as a jump and is recorded.
bool RecorderCore::needs_trailing_gap(const Session& s, const std::string& device_id) const {
  if (s.end_sequence == 0) return false;
  auto it = devices_.find(device_id);
  return it != devices_.end() && it->second.gaps.has_last() && it->second.gaps.last() < s.end_sequence;
}

// Counted from the device's last received number (the START anchor when the
// whole session was lost) to the session's last published one.
void RecorderCore::trailing_gap(Session& s, const SessionIdentity& key) {
  s.trailed = true;
  if (!needs_trailing_gap(s, key.device_id)) return;
  Device& dev = device(key.device_id);
  const std::uint64_t first = dev.gaps.last() + 1;
  const std::int64_t before = s.last_sample_utc_ns != 0 ? s.last_sample_utc_ns : s.start_utc_ns;
  record_gap(key.device_id, &s, key.session_id, first, s.end_sequence - first + 1, before, s.record.ended_utc_ns);
  // The stream continues after the session: its next sample must not count
  // the same numbers again. Soft: a sample of the session still arriving
  // later is taken as a first sample, not as a counter reset.
  dev.gaps.anchor(s.end_sequence);
}

bool RecorderCore::closing_pending() const noexcept {
  for (const auto& [key, s] : sessions_)
    if (s.closing && !s.trailed) return true;
  return false;
}

void RecorderCore::on_sample(const StateSample& s) {
  ++counters_.samples_in;
  const bool same = last_.dev != nullptr && last_.device == s.device_id && last_.session == s.session_id;
  if (!same) {
    last_.dev = nullptr;
    last_.ss = nullptr;
    last_.device = s.device_id;
    last_.session = s.session_id;
    last_.key.device_id = s.device_id.str();
    last_.key.session_id = s.session_id.str();  // "" outside a session
  }
  const SessionIdentity& key = last_.key;
  const std::string& device_id = key.device_id;
  Device& dev = same ? *last_.dev : device(device_id);
  last_.dev = &dev;
  if (!held_.empty() && hold(s, device_id)) [[unlikely]]
    return;
  if (dev.resumed) {
    if (s.sequence <= dev.stored_sequence && s.t_utc_ns <= dev.stored_t_utc_ns) {
      ++counters_.duplicates;  // stored already (by the previous owner of the device)
      return;
    }
    dev.resumed = false;
  }
  const std::uint64_t previous = dev.gaps.last();
  const auto obs = dev.gaps.observe(s.sequence);
  if (obs.kind == GapDetector::Kind::kDuplicate) {
    ++counters_.duplicates;
    return;
  }
  Session* ss = nullptr;
  if (!s.session_id.empty()) {
    ss = last_.ss != nullptr ? last_.ss : session(key, s.t_utc_ns, true);
    last_.ss = ss;
  }
  if (obs.kind == GapDetector::Kind::kGap) {
    record_gap(device_id, ss, ss ? key.session_id : "", obs.first_missing, obs.count, dev.last_t_utc_ns, s.t_utc_ns);
  } else if (obs.kind == GapDetector::Kind::kReset) {
    ++counters_.sequence_resets;
    // The device restarted (its numbering began again). A session it had
    // open and did not continue will never get its STOP or ABORT: close it
    // at its last sample, so it does not stay open for ever.
    if (!dev.session_id.empty() && dev.session_id != key.session_id) {
      SessionEventRecord e;
      e.device_id = device_id;
      e.session_id = dev.session_id;
      e.t_utc_ns = dev.last_t_utc_ns;
      e.kind = EventKind::kAbort;
      e.state_sequence = previous;
      e.detail = "closed by the recorder: the device restarted (sequence " + std::to_string(previous) + " -> " +
                 std::to_string(s.sequence) + ") without ending this session";
      ++counters_.sessions_abandoned;
      on_event(e);  // sessions_ is a std::map: ss stays valid
      // Its end is the old numbering's: no trailing gap against the new one.
      if (auto it = sessions_.find({device_id, e.session_id}); it != sessions_.end()) it->second.end_sequence = 0;
    }
    note(ss ? key : SessionIdentity{device_id, ""}, EventKind::kRecorderSequenceReset, s.t_utc_ns, s.sequence,
         "device sequence number went back from " + std::to_string(previous) + " to " + std::to_string(s.sequence));
  }
  dev.last_t_utc_ns = s.t_utc_ns;
  dev.progress_dirty = true;
  // An ended session (kept for the late-sample grace) takes only samples
  // stamped up to its end.
  if (ss && ss->ended && s.t_utc_ns > ss->record.ended_utc_ns) ss = nullptr;
  dev.session_id = ss && !ss->ended ? key.session_id : "";
  if (!ss) {
    ++counters_.samples_idle;
    return;
  }
  auto& r = ss->record;
  if (r.samples_recorded == 0 && r.first_sequence == 0) {
    r.first_sequence = s.sequence;
    ss->first_sample_utc_ns = s.t_utc_ns;
    // Nothing before this sample to compare with: what the session lost
    // before it is known only from the START event's sequence.
    if (obs.kind == GapDetector::Kind::kFirst || obs.kind == GapDetector::Kind::kReset) {
      ss->first_unanchored = true;
      if (ss->start_sequence != 0) leading_gap(*ss, key);
    }
  }
  ++r.samples_recorded;
  r.last_sequence = s.sequence;
  ss->last_sample_utc_ns = s.t_utc_ns;
  ss->dirty = true;
  if (!ss->known_blocks.count(s.block_index)) block(*ss, s.block_index, s.t_utc_ns, s.mode);
  batch_.samples.push_back(s);
}

void RecorderCore::on_event(const SessionEventRecord& e) {
  if (e.session_id.empty()) {
    batch_.events.push_back(e);
    return;
  }
  // Looked up first: a device first seen while the store is unreachable holds the event.
  Device& dev = device(e.device_id);
  if (!held_.empty() && hold(e, e.device_id)) return;
  batch_.events.push_back(e);
  const SessionIdentity key{e.device_id, e.session_id};
  Session* s = session(key, e.t_utc_ns, true);
  if (!s) return;  // a late event of a session already closed: stored, nothing to update
  auto& r = s->record;
  s->dirty = true;
  switch (e.kind) {
    case EventKind::kStart:
      // Samples may arrive before the START event: the session starts at the earlier.
      r.started_utc_ns = std::min(r.started_utc_ns, e.t_utc_ns);
      r.patient_id = e.patient_id;
      r.prescription_id = e.prescription_id;
      r.prescription_version = e.prescription_version;
      dev.session_id = e.session_id;
      if (e.state_sequence != 0 && s->start_sequence == 0) {
        s->start_sequence = e.state_sequence;
        s->start_utc_ns = e.t_utc_ns;
        if (!dev.gaps.has_last()) {
          // Nothing received from the device yet: its next sample should be
          // the one after START, so anything missing before it is a gap.
          dev.gaps.anchor(e.state_sequence);
          dev.last_t_utc_ns = e.t_utc_ns;
        } else if (s->first_unanchored) {
          leading_gap(*s, key);  // START arrived after the session's first samples
        }
      }
      break;
    case EventKind::kBlockStart: {
      auto& b = block(*s, e.block_index, e.t_utc_ns, e.mode);
      b.started_utc_ns = e.t_utc_ns;  // the event is authoritative over an implicit start
      b.mode = e.mode;
      b.ended_utc_ns = 0;
      break;
    }
    case EventKind::kRepetition: {
      auto& b = block(*s, e.block_index, e.t_utc_ns, e.mode);
      // Works for 0- and 1-based repetition numbers alike.
      b.repetitions = std::max(b.repetitions + 1, e.repetition);
      break;
    }
    case EventKind::kBlockEnd: {
      auto& b = block(*s, e.block_index, e.t_utc_ns, e.mode);
      if (b.ended_utc_ns == 0) {
        b.ended_utc_ns = e.t_utc_ns;
        ++r.blocks_completed;
      }
      s->block_closed = true;
      break;
    }
    case EventKind::kStop:
    case EventKind::kAbort:
      for (auto& [i, b] : s->blocks) {
        if (b.ended_utc_ns == 0) b.ended_utc_ns = e.t_utc_ns;
      }
      r.ended_utc_ns = e.t_utc_ns;
      r.end_reason = e.kind == EventKind::kStop ? EndReason::kStopped : EndReason::kAborted;
      s->ended = true;
      if (e.state_sequence != 0) s->end_sequence = e.state_sequence;
      if (dev.session_id == e.session_id) dev.session_id.clear();
      break;
    default:
      break;  // pause, resume, rest: kept in the event log, used by the metrics
  }
}

void RecorderCore::release_device(const std::string& device_id) {
  last_ = {};  // it may point at the device and its sessions erased below
  devices_.erase(device_id);
  if (auto h = held_.find(device_id); h != held_.end()) {
    held_rows_ -= h->second.size();
    held_.erase(h);
  }
  adopted_.erase(device_id);
  for (auto it = sessions_.begin(); it != sessions_.end();)
    it = it->first.device_id == device_id ? sessions_.erase(it) : std::next(it);
  // Closed-session cache entries of the device stay true (an end is never undone).
}

void RecorderCore::adopt_device(const std::string& device_id, std::string why) {
  release_device(device_id);
  adopted_[device_id] = std::move(why);
}

RecorderCore::Discarded RecorderCore::discard_device(const std::string& device_id, std::string why) {
  Discarded out;
  auto drop = [&](auto& rows, auto device_of, std::size_t& count) {
    const auto before = rows.size();
    rows.erase(std::remove_if(rows.begin(), rows.end(), [&](const auto& r) { return device_of(r) == device_id; }),
               rows.end());
    count += before - rows.size();
  };
  // Moved out in order, the others kept in order.
  auto take = [&](auto& rows, auto& into) {
    auto keep = rows.begin();
    for (auto it = rows.begin(); it != rows.end(); ++it) {
      if (it->device_id == device_id) into.push_back(std::move(*it));
      else if (keep != it) *keep++ = std::move(*it);
      else ++keep;
    }
    rows.erase(keep, rows.end());
  };
  drop(batch_.samples, [](const StateSample& s) { return s.device_id.view(); }, out.samples);
  drop(batch_.gaps, [](const GapRecord& g) -> std::string_view { return g.device_id; }, out.gaps);
  std::size_t summaries = 0;  // recomputed from the store by the summariser's next job
  drop(batch_.summaries, [](const SummaryRecord& r) -> std::string_view { return r.key.device_id; }, summaries);
  take(batch_.device_infos, out.records.device_infos);
  take(batch_.events, out.records.events);
  take(batch_.faults, out.records.faults);
  take(batch_.commands, out.records.commands);
  take(batch_.prescriptions, out.records.prescriptions);
  if (auto h = held_.find(device_id); h != held_.end()) {
    for (auto& r : h->second) {
      if (auto* e = std::get_if<SessionEventRecord>(&r)) out.records.events.push_back(std::move(*e));
      else if (auto* f = std::get_if<FaultRecord>(&r)) out.records.faults.push_back(std::move(*f));
      else ++out.samples;
    }
  }
  // Its session and progress snapshots are rebuilt by prepare_batch from what adopt_device leaves: nothing.
  adopt_device(device_id, std::move(why));
  return out;
}

void RecorderCore::replay(Records r) {
  for (auto& d : r.device_infos) on_device_info(std::move(d));
  for (const auto& e : r.events) on_event(e);
  for (auto& f : r.faults) on_fault(std::move(f));
  for (auto& c : r.commands) on_command(std::move(c));
  for (auto& p : r.prescriptions) on_prescription(std::move(p));
}

void RecorderCore::on_fault(FaultRecord f) {
  if (f.session_id.empty()) {
    const std::string& current = device(f.device_id).session_id;
    if (!held_.empty() && hold(f, f.device_id)) return;  // its session is known once the device is taken
    f.session_id = current;
  }
  batch_.faults.push_back(std::move(f));
}

template <class R>
bool RecorderCore::hold(const R& r, std::string_view device_id) {
  auto h = held_.find(device_id);
  if (h == held_.end()) return false;
  h->second.emplace_back(r);
  ++held_rows_;
  return true;
}

void RecorderCore::take_held() {
  for (auto it = held_.begin(); it != held_.end();) {
    if (!store_.progress(it->first)) {
      ++it;  // still unreachable: at the next batch
      continue;
    }
    const std::string id = it->first;
    std::vector<Held> records = std::move(it->second);
    held_rows_ -= records.size();
    it = held_.erase(it);
    // Looked up again by the first record (the store answers now), as if it had answered at once.
    last_ = {};
    devices_.erase(id);
    for (auto& r : records) {
      std::visit(
          [&](auto& v) {
            using T = std::decay_t<decltype(v)>;
            if constexpr (std::is_same_v<T, StateSample>) {
              --counters_.samples_in;  // counted when it arrived
              on_sample(v);
            } else if constexpr (std::is_same_v<T, SessionEventRecord>) {
              on_event(v);
            } else {
              on_fault(std::move(v));
            }
          },
          r);
    }
  }
}

void RecorderCore::on_command(CommandRecord c) { batch_.commands.push_back(std::move(c)); }

void RecorderCore::on_prescription(PrescriptionRecord p) { batch_.prescriptions.push_back(std::move(p)); }

void RecorderCore::on_device_info(DeviceInfoRecord d) { batch_.device_infos.push_back(std::move(d)); }

const WriteBatch& RecorderCore::prepare_batch() {
  if (!held_.empty()) take_held();
  // Snapshots are rebuilt each time, so a batch the store refused can be
  // retried without duplicating them.
  batch_.sessions.clear();
  batch_.blocks.clear();
  batch_.device_progress.clear();
  // Sessions closing with this batch: their trailing gap, computed now so
  // that late samples which arrived since still count as received.
  for (auto& [key, s] : sessions_) {
    if (s.closing && !s.trailed) trailing_gap(s, key);
  }
  for (auto& [key, s] : sessions_) {
    if (!s.dirty) continue;
    batch_.sessions.push_back(s.record);
    for (const auto& [i, b] : s.blocks) batch_.blocks.push_back(b);
  }
  for (const auto& [id, d] : devices_) {
    if (d.progress_dirty && d.gaps.has_last()) batch_.device_progress.push_back({id, d.gaps.last(), d.last_t_utc_ns});
  }
  return batch_;
}

std::vector<SummaryJob> RecorderCore::batch_written(std::int64_t now_mono_ns) {
  std::vector<SummaryJob> jobs;
  last_ = {};  // sessions_ may lose entries below
  counters_.samples_batched += batch_.samples.size();
  for (auto it = sessions_.begin(); it != sessions_.end();) {
    Session& s = it->second;
    if (s.ended && s.ended_seen_mono_ns < 0) s.ended_seen_mono_ns = now_mono_ns;
    // now_mono_ns = max: the recorder's final batch, which ends every grace
    // (also of a session whose end was first seen in this very batch).
    const bool due = s.ended && (now_mono_ns == std::numeric_limits<std::int64_t>::max() ||
                                 now_mono_ns - s.ended_seen_mono_ns >= grace_ns_);
    // A session whose last samples have not arrived is kept for one more
    // batch, which carries its trailing gap and its final counters.
    const bool forget = s.trailed || (due && !needs_trailing_gap(s, it->first.device_id));
    if (due && !forget) s.closing = true;
    if (forget) {
      jobs.push_back({it->first, true});
    } else if (s.block_closed) {
      jobs.push_back({it->first, false});
    }
    s.dirty = false;
    s.block_closed = false;
    if (!s.ended) {
      for (auto b = s.blocks.begin(); b != s.blocks.end();) {
        b = b->second.ended_utc_ns ? s.blocks.erase(b) : std::next(b);
      }
    }
    if (forget) {
      closed_.insert(it->first);
      it = sessions_.erase(it);
    } else {
      ++it;
    }
  }
  for (auto& [id, d] : devices_) d.progress_dirty = false;
  batch_.clear();
  return jobs;
}

}  // namespace rehab::recording
