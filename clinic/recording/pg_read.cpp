// PgStore, reading: sessions and their records, the device's progress,
// recorder runs and a session's samples (rows and blocks in keyset pages,
// merged in time order by sample_stream.hpp). Records are built by
// record_columns.hpp, shared with SqliteStore.
#include <limits>
#include <utility>
#include <vector>

#include "clinic/recording/pg_store_impl.hpp"
#include "clinic/recording/record_columns.hpp"
#include "clinic/recording/sample_stream.hpp"

namespace rehab::recording {

using pg::Opt;
using pg::PgCols;

namespace {

// Every row of r as a record.
template <class Read>
auto all(const pqxx::result& r, Read&& read) {
  std::vector<decltype(read(std::declval<PgCols>()))> out;
  out.reserve(r.size());
  for (const auto& row : r) out.push_back(read(PgCols(row)));
  return out;
}

// The first row of r as a record, or nullopt.
template <class Read>
auto first(const pqxx::result& r, Read&& read) {
  using T = decltype(read(std::declval<PgCols>()));
  if (r.empty()) return std::optional<T>();
  return std::optional<T>(read(PgCols(r[0])));
}

}  // namespace

// Runs a read in its own read-only transaction (reconnecting first after a
// lost connection); exceptions become errors naming the store.
#define REHAB_PG_READ(body)                                                                   \
  if (auto c = impl_->ensure(); !c) return tl::unexpected(c.error());                         \
  try {                                                                                       \
    pqxx::read_transaction tx(*impl_->conn);                                                  \
    body                                                                                      \
  } catch (const std::exception& e) {                                                         \
    const auto failure = pgsql::describe(e);                                                  \
    impl_->lost_connection(failure);                                                          \
    return error("PostgreSQL " + shown_ + " site " + site_ + ": read: " + failure.message);   \
  }

Result<std::vector<SessionInfo>> PgStore::sessions(const SessionFilter& f) {
  REHAB_PG_READ({
    return all(tx.exec_prepared("sessions", site_, f.patient_id, f.device_id, f.from_utc_ns, f.to_utc_ns, Opt()),
               detail::session_info<PgCols>);
  })
}

Result<std::optional<SessionInfo>> PgStore::session(const SessionIdentity& key) {
  REHAB_PG_READ({
    return first(tx.exec_prepared("sessions", site_, Opt(), key.device_id, Opt(), Opt(), key.session_id),
                 detail::session_info<PgCols>);
  })
}

Result<std::vector<SessionInfo>> PgStore::sessions_with_id(const std::string& session_id) {
  REHAB_PG_READ({
    return all(tx.exec_prepared("sessions", site_, Opt(), Opt(), Opt(), Opt(), session_id),
               detail::session_info<PgCols>);
  })
}

Result<std::vector<BlockRecord>> PgStore::blocks(const SessionIdentity& key) {
  REHAB_PG_READ({
    return all(tx.exec_prepared("blocks", site_, key.device_id, key.session_id),
               [&](PgCols c) { return detail::block_record(c, key); });
  })
}

Result<std::vector<SessionEventRecord>> PgStore::events(const SessionIdentity& key) {
  REHAB_PG_READ({
    return all(tx.exec_prepared("events", site_, key.device_id, key.session_id),
               [&](PgCols c) { return detail::event_record(c, key); });
  })
}

Result<std::vector<FaultRecord>> PgStore::faults(const SessionIdentity& key) {
  REHAB_PG_READ({
    return all(tx.exec_prepared("faults", site_, key.device_id, key.session_id),
               [&](PgCols c) { return detail::fault_record(c, key); });
  })
}

Result<std::vector<GapRecord>> PgStore::gaps(const SessionIdentity& key) {
  REHAB_PG_READ({
    return all(tx.exec_prepared("gaps", site_, key.device_id, key.session_id),
               [&](PgCols c) { return detail::gap_record(c, key); });
  })
}

Result<std::vector<SummaryRecord>> PgStore::summaries(const SessionIdentity& key) {
  REHAB_PG_READ({
    return all(tx.exec_prepared("summaries", site_, key.device_id, key.session_id),
               [&](PgCols c) { return detail::summary_record(c, key); });
  })
}

Result<std::optional<DeviceInfoRecord>> PgStore::device(const std::string& device_id) {
  REHAB_PG_READ({ return first(tx.exec_prepared("device", site_, device_id), detail::device_record<PgCols>); })
}

Result<std::optional<DeviceProgress>> PgStore::progress(const std::string& device_id) {
  REHAB_PG_READ({
    return first(tx.exec_prepared("last_sequence", site_, device_id), [&](PgCols c) {
      DeviceProgress p{device_id, 0, 0};
      p.last_sequence = c.u64();
      p.last_seen_utc_ns = c.i64();
      return p;
    });
  })
}

Result<std::vector<RunRecord>> PgStore::runs() {
  REHAB_PG_READ({ return all(tx.exec_prepared("runs", site_), detail::run_record<PgCols>); })
}

namespace {

// Rows of state_samples (recorded before sample blocks), in keyset pages.
class PgRows final : public detail::RowSource {
 public:
  PgRows(pqxx::transaction_base& tx, std::int64_t ref, const TimeRange& range)
      : tx_(tx), ref_(ref), after_t_(range.from_utc_ns), to_(range.to_utc_ns) {}
  Result<bool> next(StateSample& s) override {
    if (i_ >= page_.size()) {
      if (done_) return false;
      page_ = tx_.exec_prepared("samples", ref_, after_t_, after_seq_, to_, pg::kSamplePage);
      i_ = 0;
      done_ = static_cast<std::int64_t>(page_.size()) < pg::kSamplePage;
      if (page_.empty()) return false;
    }
    detail::read_sample_row(pg::PgCols(page_[static_cast<pqxx::result::size_type>(i_++)]), s);
    after_t_ = s.t_utc_ns;
    after_seq_ = pg::s64(s.sequence);
    return true;
  }

 private:
  pqxx::transaction_base& tx_;
  std::int64_t ref_;
  // (t, seq) strictly after the cursor: start just before the range.
  std::int64_t after_t_, after_seq_ = std::numeric_limits<std::int64_t>::min(), to_;
  pqxx::result page_;
  std::size_t i_ = 0;
  bool done_ = false;
};

class PgBlocks final : public detail::BlockSource {
 public:
  PgBlocks(pqxx::transaction_base& tx, std::int64_t ref, const TimeRange& range)
      : tx_(tx), ref_(ref), range_(range), after_t_(std::numeric_limits<std::int64_t>::min()) {}
  Result<bool> next(detail::StoredBlock& b) override {
    if (i_ >= page_.size()) {
      if (done_) return false;
      page_ = tx_.exec_prepared("sample_blocks", ref_, after_t_, range_.from_utc_ns, range_.to_utc_ns, after_id_,
                                pg::kBlockPage);
      i_ = 0;
      done_ = static_cast<std::int64_t>(page_.size()) < pg::kBlockPage;
      if (page_.empty()) return false;
    }
    const auto q = page_[static_cast<pqxx::result::size_type>(i_++)];
    b.t_first_utc_ns = pg::i64(q[0]);
    after_t_ = b.t_first_utc_ns;
    after_id_ = pg::i64(q[1]);
    const pqxx::binarystring data(q[2]);
    b.data.assign(data.get(), data.size());
    return true;
  }

 private:
  pqxx::transaction_base& tx_;
  std::int64_t ref_;
  TimeRange range_;
  std::int64_t after_t_, after_id_ = std::numeric_limits<std::int64_t>::min();
  pqxx::result page_;
  std::size_t i_ = 0;
  bool done_ = false;
};

}  // namespace

Status PgStore::for_each_sample(const SessionIdentity& key, const TimeRange& range,
                                const std::function<bool(const StateSample&)>& visit) {
  REHAB_PG_READ({
    const auto ref = tx.exec_prepared("session_ref", site_, key.device_id, key.session_id);
    if (ref.empty()) return {};
    const auto session_ref = ref[0][0].as<std::int64_t>();
    DeviceKey device;
    EntityKey session;
    device.assign(key.device_id);
    session.assign(key.session_id);
    PgRows rows(tx, session_ref, range);
    PgBlocks blocks(tx, session_ref, range);
    auto st = detail::merge_samples(&rows, schema_version_ >= 2 ? &blocks : nullptr, range, device, session, visit);
    if (!st) return error("PostgreSQL " + shown_ + " site " + site_ + ": " + st.error().message);
    return {};
  })
}

}  // namespace rehab::recording
