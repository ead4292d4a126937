// PgStore, writing: a batch in one transaction under the site's advisory
// lock; samples as blocks (through detail::BlockWriter, whose row operations
// are here) or as rows with COPY.
#include <algorithm>
#include <span>
#include <tuple>
#include <utility>
#include <vector>

#include "clinic/recording/pg_store_impl.hpp"

namespace rehab::recording {

using pg::arr;
using pg::Opt;
using pg::opt_ns;
using pg::real;
using pg::s64;

Result<std::int64_t> PgStore::Impl::ref_of(pqxx::transaction_base& tx, const SessionIdentity& k) {
  if (auto it = refs.find(k); it != refs.end()) return it->second;
  const auto r = tx.exec_prepared("session_ref", site, k.device_id, k.session_id);
  if (r.empty()) return std::int64_t{0};
  const auto id = r[0][0].as<std::int64_t>();
  refs.emplace(k, id);
  return id;
}

DeviceModel PgStore::Impl::model_of(pqxx::transaction_base& tx, std::string_view device_id) {
  if (auto it = models.find(device_id); it != models.end()) return it->second;
  const auto r = tx.exec_prepared("device_model", site, std::string(device_id));
  const auto m = r.empty() ? DeviceModel::kUnknown : static_cast<DeviceModel>(pg::i64(r[0][0]));
  models.emplace(std::string(device_id), m);
  return m;
}

// The sample_blocks rows of BlockWriter, in the batch's transaction (libpqxx
// throws; PgStore::write turns that into the batch's error).
class PgStore::Impl::BlockRows final : public detail::BlockRows {
 public:
  BlockRows(Impl& impl, pqxx::transaction_base& tx) : impl_(impl), tx_(tx) {}
  Result<std::int64_t> session_ref(const SessionIdentity& key) override { return impl_.ref_of(tx_, key); }
  Result<DeviceModel> model(std::string_view device_id) override { return impl_.model_of(tx_, device_id); }
  Result<std::int64_t> insert(std::int64_t ref, const BlockBounds& b, std::size_t n,
                              const std::string& data) override {
    return tx_
        .exec_prepared1("insert_sample_block", ref, b.t_first_utc_ns, b.t_last_utc_ns, s64(b.first_sequence),
                        s64(b.last_sequence), static_cast<std::int64_t>(n),
                        pqxx::binarystring(data.data(), data.size()))[0]
        .as<std::int64_t>();
  }
  Result<std::optional<std::string>> data(std::int64_t id) override {
    const auto r = tx_.exec_prepared("select_sample_block", id);
    if (r.empty()) return std::optional<std::string>();
    const pqxx::binarystring data(r[0][0]);
    return std::optional<std::string>(std::in_place, data.get(), data.size());
  }
  Status remove(std::int64_t id) override {
    tx_.exec_prepared("delete_sample_block", id);
    return {};
  }

 private:
  Impl& impl_;
  pqxx::transaction_base& tx_;
};

Status PgStore::Impl::write_rows(const WriteBatch& b, pqxx::transaction_base& tx) {
  for (const auto& d : b.device_infos) {
    tx.exec_prepared("upsert_device_info", site, d.device_id, static_cast<std::int32_t>(d.model), d.serial,
                     d.software_version, d.hardware_backend, real(d.control_rate_hz), real(d.state_rate_hz),
                     static_cast<std::int64_t>(d.calibration_version), d.started_utc_ns, d.detail_json);
    models[d.device_id] = d.model;
  }
  for (const auto& p : b.device_progress) {
    tx.exec_prepared("upsert_progress", site, p.device_id, s64(p.last_sequence), p.last_seen_utc_ns);
  }
  for (const auto& s : b.sessions) {
    tx.exec_prepared("ensure_device", site, s.key.device_id);
    tx.exec_prepared("upsert_session", site, s.key.device_id, s.key.session_id, s.patient_id, s.prescription_id,
                     static_cast<std::int64_t>(s.prescription_version), s.started_utc_ns, opt_ns(s.ended_utc_ns),
                     static_cast<std::int32_t>(s.end_reason), static_cast<std::int64_t>(s.blocks_completed),
                     s64(s.samples_recorded), s64(s.samples_lost), static_cast<std::int64_t>(s.gaps),
                     s64(s.first_sequence), s64(s.last_sequence));
  }
  auto need_ref = [&](const SessionIdentity& k) -> Result<std::int64_t> {
    auto r = ref_of(tx, k);
    if (!r) return r;
    if (*r == 0) return tl::unexpected(detail::session_not_stored(k));
    return r;
  };
  auto opt_ref = [&](const std::string& device, const std::string& session) -> Result<Opt> {
    if (session.empty()) return Opt();
    auto r = ref_of(tx, {device, session});
    if (!r) return tl::unexpected(r.error());
    return *r ? Opt(std::to_string(*r)) : Opt();
  };
  for (const auto& blk : b.blocks) {
    auto ref = need_ref(blk.key);
    if (!ref) return tl::unexpected(ref.error());
    tx.exec_prepared("upsert_block", *ref, static_cast<std::int64_t>(blk.block_index), blk.mode,
                     blk.started_utc_ns, opt_ns(blk.ended_utc_ns), static_cast<std::int64_t>(blk.repetitions));
  }
  if (format == SampleFormat::kBlocks) {
    BlockRows block_rows(*this, tx);
    if (auto st = blocks.write(b.samples, block_rows); !st) return st;
    if (auto st = blocks.merge_ended(b, block_rows); !st) return st;
  } else if (!b.samples.empty()) {
    // COPY: one round trip for the whole batch, inside the batch's transaction.
    // Session refs are resolved first so that the COPY is not interleaved with queries.
    std::vector<std::int64_t> sample_refs(b.samples.size());
    SessionIdentity last_key;
    std::int64_t last_ref = 0;
    for (std::size_t i = 0; i < b.samples.size(); ++i) {
      const auto& s = b.samples[i];
      if (last_ref == 0 || s.device_id.view() != last_key.device_id || s.session_id.view() != last_key.session_id) {
        last_key = {s.device_id.str(), s.session_id.str()};
        auto ref = need_ref(last_key);
        if (!ref) return tl::unexpected(ref.error());
        last_ref = *ref;
      }
      sample_refs[i] = last_ref;
    }
    static const std::vector<std::string> cols = {
        "session_ref",    "seq",           "cycle",          "t_utc_ns",         "t_mono_ns",     "block_index",
        "repetition",     "mode",          "safety",         "fault",            "joint_position", "joint_velocity",
        "joint_effort",   "joint_reference", "task_position", "task_velocity",   "task_reference", "force",
        "torque",         "condition_number", "loop_overruns"};
    pqxx::stream_to copy(tx, "state_samples", cols);
    for (std::size_t i = 0; i < b.samples.size(); ++i) {
      const auto& s = b.samples[i];
      copy << std::make_tuple(sample_refs[i], s64(s.sequence), s64(s.cycle), s.t_utc_ns, s.t_mono_ns,
                              static_cast<std::int64_t>(s.block_index), static_cast<std::int64_t>(s.repetition),
                              s.mode, s.safety, s.active_fault, arr(s.joint_position_si), arr(s.joint_velocity_si),
                              arr(s.joint_effort_si), arr(s.joint_reference_si), arr(s.task_position_si),
                              arr(s.task_velocity_si), arr(s.task_reference_si), arr(s.force_N), arr(s.torque_Nm),
                              real(s.condition_number), s64(s.loop_overruns));
    }
    copy.complete();
  }
  for (const auto& e : b.events) {
    auto ref = opt_ref(e.device_id, e.session_id);
    if (!ref) return tl::unexpected(ref.error());
    tx.exec_prepared("insert_event", site, e.device_id, *ref, s64(e.event_sequence), e.t_utc_ns,
                     static_cast<std::int32_t>(e.kind), e.patient_id, e.prescription_id,
                     static_cast<std::int64_t>(e.prescription_version), static_cast<std::int64_t>(e.block_index),
                     static_cast<std::int64_t>(e.repetition), e.mode, s64(e.state_sequence), e.detail);
  }
  for (const auto& f : b.faults) {
    auto ref = opt_ref(f.device_id, f.session_id);
    if (!ref) return tl::unexpected(ref.error());
    tx.exec_prepared("insert_fault", site, f.device_id, *ref, s64(f.fault_sequence), f.t_utc_ns, f.code, f.severity,
                     f.active, static_cast<std::int64_t>(f.axis), real(f.measured_si), real(f.limit_si), f.message);
  }
  for (const auto& c : b.commands) {
    tx.exec_prepared("insert_command", site, c.device_id, c.session_id, s64(c.command_sequence), c.t_utc_ns, c.kind,
                     c.issuer, c.block_json, static_cast<std::int64_t>(c.calibration_version));
  }
  for (const auto& p : b.prescriptions) {
    tx.exec_prepared("insert_prescription", site, p.device_id, p.prescription_id, static_cast<std::int64_t>(p.version),
                     p.patient_id, p.therapist_id, p.issued_utc_ns, p.active, p.body_json, p.seen_utc_ns);
  }
  for (const auto& g : b.gaps) {
    auto ref = opt_ref(g.device_id, g.session_id);
    if (!ref) return tl::unexpected(ref.error());
    tx.exec_prepared("insert_gap", site, g.device_id, *ref, s64(g.first_missing), s64(g.count), g.before_utc_ns,
                     g.after_utc_ns);
  }
  for (const auto& s : b.summaries) {
    auto ref = need_ref(s.key);
    if (!ref) return tl::unexpected(ref.error());
    const auto& m = s.metrics;
    auto marr = [](const Axes& a) { return arr(a); };
    tx.exec_prepared("upsert_summary", *ref, static_cast<std::int64_t>(m.block_index), s.computed_utc_ns,
                     m.mode, s64(m.samples), real(m.movement_time_s), marr(m.tracking_md_si), marr(m.tracking_rmsd_si),
                     marr(m.min_si), marr(m.max_si), marr(m.rom_si), real(m.path_length_si), real(m.mean_speed_si),
                     real(m.peak_speed_si), real(m.sparc), real(m.log_dimensionless_jerk),
                     static_cast<std::int64_t>(m.velocity_peaks), real(m.force_mean_N), real(m.force_peak_N),
                     real(m.force_rms_N), real(m.torque_mean_Nm), real(m.torque_peak_Nm),
                     static_cast<std::int64_t>(m.repetitions_completed));
  }
  if (b.run) {
    const auto& r = *b.run;
    tx.exec_prepared("upsert_run", site, r.run_id, r.started_utc_ns, r.updated_utc_ns, opt_ns(r.stopped_utc_ns),
                     r.host, r.pid, s64(r.samples_received), s64(r.samples_stored), s64(r.samples_dropped),
                     s64(r.records_dropped), s64(r.samples_idle), s64(r.duplicates));
  }
  return {};
}

namespace {

bool same_gap(const GapRecord& a, const GapRecord& b) {
  return a.device_id == b.device_id && a.session_id == b.session_id && a.first_missing == b.first_missing &&
         a.count == b.count && a.before_utc_ns == b.before_utc_ns && a.after_utc_ns == b.after_utc_ns;
}

// The batch without what a write that committed unanswered stored of it:
// each device's samples up to that write's last one (the caller repeats a
// failed batch with new rows appended) and its gaps. Everything else in a
// batch is an upsert or ON CONFLICT DO NOTHING: stored again, it changes nothing.
WriteBatch without_committed(const WriteBatch& b, const std::map<std::string, DeviceProgress, std::less<>>& progress,
                             const std::vector<GapRecord>& gaps) {
  WriteBatch out = b;
  out.samples.clear();
  std::map<std::string, std::size_t, std::less<>> skip;  // device -> index after its committed last sample
  for (std::size_t i = 0; i < b.samples.size(); ++i) {
    const auto& s = b.samples[i];
    auto p = progress.find(s.device_id.view());
    if (p != progress.end() && s.sequence == p->second.last_sequence && s.t_utc_ns == p->second.last_seen_utc_ns)
      skip[std::string(s.device_id.view())] = i + 1;
  }
  for (std::size_t i = 0; i < b.samples.size(); ++i) {
    auto k = skip.find(b.samples[i].device_id.view());
    if (k == skip.end() || i >= k->second) out.samples.push_back(b.samples[i]);
  }
  out.gaps.clear();
  for (const auto& g : b.gaps) {
    if (std::none_of(gaps.begin(), gaps.end(), [&](const GapRecord& x) { return same_gap(x, g); }))
      out.gaps.push_back(g);
  }
  return out;
}

}  // namespace

Status PgStore::write(const WriteBatch& batch) {
  if (batch.empty()) return {};
  auto& m = *impl_;
  if (auto c = m.ensure(); !c) return error(c.error().message + "; batch not stored");
  if (m.group) {
    // One of several writers: only devices this connection holds; no site
    // lock (no two writers share a row, so their commits run in parallel).
    if (auto d = m.group->foreign_device(batch))
      return error("PostgreSQL " + shown_ + " site " + site_ + ": write refused, batch not stored: device " + *d +
                   " is not held by recorder " + m.group->member_id() + " (another recorder records it)");
  }
  std::optional<WriteBatch> deduped;
  if (m.dedupe_next) deduped = without_committed(batch, m.skip_progress, m.skip_gaps);
  const WriteBatch& b = deduped ? *deduped : batch;
  Status st;
  std::optional<std::int64_t> xid;
  bool committing = false;
  try {
    pqxx::work tx(*m.conn);
    if (!m.group) tx.exec_prepared("lock_site", site_);
    // Known before COMMIT: if its answer is lost, the reconnect asks the server what became of it.
    xid = tx.exec1("SELECT txid_current()")[0].as<std::int64_t>();
    st = m.write_rows(b, tx);
    if (st) {
      committing = true;
      tx.commit();  // else the destructor rolls back
    }
  } catch (const pqxx::in_doubt_error& e) {
    st = error(pgsql::describe(e).message);
    m.lost_connection({"", st.error().message, true});
    if (xid) m.doubt_xid = xid;
  } catch (const std::exception& e) {
    const auto f = pgsql::describe(e);
    st = error(f.message);
    // A connection lost while committing: the outcome is unknown, as above.
    if (m.lost_connection(f) && committing && xid) m.doubt_xid = xid;
  }
  if (!st) {
    m.refs.clear();  // ids inserted in the rolled-back transaction are gone
    m.models.clear();
    m.blocks.forget();  // their blocks stay as committed (small ones are never merged then)
    if (m.doubt_xid) {
      // What the retry skips if that write committed after all.
      m.doubt_progress.clear();
      for (const auto& p : b.device_progress) m.doubt_progress[p.device_id] = p;
      m.doubt_gaps = b.gaps;
    }
    return error("PostgreSQL " + shown_ + " site " + site_ + ": write failed, batch not stored: " + st.error().message);
  }
  m.dedupe_next = false;
  m.skip_progress.clear();
  m.skip_gaps.clear();
  if (m.options.exclusive || m.group)
    for (const auto& p : batch.device_progress) m.committed[p.device_id] = p;
  return {};
}

}  // namespace rehab::recording
