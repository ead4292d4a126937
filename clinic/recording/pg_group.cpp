// PgStore, several writers of one site: membership leases and per-device
// session advisory locks (WriterGroup). Statements run outside transactions:
// the locks are the connection's, not a transaction's.
#include <unistd.h>

#include <algorithm>

#include "clinic/recording/pg_store_impl.hpp"

namespace rehab::recording {

namespace {
// Advisory lock names, hashed by the server (hashtextextended: 64 bits, so
// two devices of a clinic never share a lock in practice). The recorder
// members' and the devices' names have their own prefixes; the site-wide
// write lock (pg_store.cpp) is another.
std::string member_lock(const std::string& site, const std::string& member) {
  return "rehablink-recorder-member:" + site + "/" + member;
}
std::string device_lock(const std::string& site, std::string_view device) {
  return "rehablink-recording-device:" + site + "/" + std::string(device);
}
std::string host_name() {
  char buf[256] = {};
  if (gethostname(buf, sizeof buf - 1) != 0) return "";
  return buf;
}

// The live members: lease not expired and the member lock held by some
// connection (a killed member's is released when its connection closes, so
// it is gone at the next heartbeat of the others, not only after its lease).
constexpr const char* kMembersSql =
    "SELECT m.member_id FROM recorder_members m WHERE m.site_id = $1 "
    "AND m.heartbeat + m.lease_ms * interval '1 millisecond' > now() "
    "AND EXISTS (SELECT 1 FROM pg_locks l WHERE l.locktype = 'advisory' AND l.granted AND l.objsubid = 1 "
    "AND l.database = (SELECT oid FROM pg_database WHERE datname = current_database()) "
    "AND l.classid = ((m.lock_key >> 32) & 4294967295)::oid AND l.objid = (m.lock_key & 4294967295)::oid) "
    "ORDER BY m.member_id";
constexpr const char* kHeartbeatSql =
    "INSERT INTO recorder_members (site_id, member_id, lock_key, host, pid, lease_ms, joined, heartbeat) "
    "VALUES ($1, $2, hashtextextended($3, 0), $4, $5, $6, now(), now()) ON CONFLICT (site_id, member_id) DO UPDATE "
    "SET lock_key = excluded.lock_key, host = excluded.host, pid = excluded.pid, lease_ms = excluded.lease_ms, "
    "heartbeat = now()";
}  // namespace

Result<std::unique_ptr<PgStore::Impl::Group>> PgStore::Impl::Group::join(Impl& impl, const PgGroupOptions& options,
                                                                         const std::string& shown) {
  if (options.member_id.empty()) return error("PostgreSQL " + shown + ": a group member needs an id");
  if (options.lease.count() < 100) return error("PostgreSQL " + shown + ": a member's lease must be at least 100 ms");
  std::unique_ptr<Group> g(new Group(impl, options, shown));
  try {
    pqxx::nontransaction n(*impl.conn);
    if (!n.exec_params1("SELECT pg_try_advisory_lock(hashtextextended($1, 0))",
                        member_lock(impl.site, options.member_id))[0]
             .as<bool>())
      return error("PostgreSQL " + shown + " site " + impl.site + ": a recorder with the id '" + options.member_id +
                   "' is already running (each recorder of a site needs its own id)");
    // Rows of members gone for a day are only history.
    n.exec_params0("DELETE FROM recorder_members WHERE site_id = $1 AND heartbeat < now() - interval '1 day'",
                   impl.site);
  } catch (const std::exception& e) {
    return error("PostgreSQL " + shown + ": cannot join the recorders of site " + impl.site + ": " +
                 pgsql::describe(e).message);
  }
  // Shared with the site's other members; refused while a recorder that
  // does not share its devices holds it exclusively (and the reverse).
  if (auto st = impl.take_recorder_lock(true, options.member_id); !st) return tl::unexpected(st.error());
  if (auto m = g->heartbeat(); !m) return tl::unexpected(m.error());
  return g;
}

Status PgStore::Impl::Group::rejoin() {
  if (left_) return {};
  try {
    pqxx::nontransaction n(*impl_.conn);
    if (!n.exec_params1("SELECT pg_try_advisory_lock(hashtextextended($1, 0))",
                        member_lock(impl_.site, options_.member_id))[0]
             .as<bool>())
      return error("the member lock of recorder '" + options_.member_id +
                   "' is still held (by this recorder's lost connection until the server notices it is gone, "
                   "or by another process with the same id)");
  } catch (const std::exception& e) {
    return error("cannot rejoin the recorders of site " + impl_.site + ": " + pgsql::describe(e).message);
  }
  if (auto st = impl_.take_recorder_lock(true, options_.member_id); !st) return st;
  try {
    pqxx::nontransaction n(*impl_.conn);
    n.exec_params0(kHeartbeatSql, impl_.site, options_.member_id, member_lock(impl_.site, options_.member_id),
                   host_name(), static_cast<std::int64_t>(getpid()), static_cast<std::int64_t>(options_.lease.count()));
    // The devices held before: taken back if still free, lost otherwise (another member took them).
    const auto before = std::move(held_);
    held_.clear();
    for (const auto& d : before) {
      if (n.exec_params1("SELECT pg_try_advisory_lock(hashtextextended($1, 0))", device_lock(impl_.site, d))[0]
              .as<bool>()) {
        held_.insert(d);
      } else {
        impl_.committed.erase(d);
        impl_.lost.push_back(d);
      }
    }
  } catch (const std::exception& e) {
    return error("cannot rejoin the recorders of site " + impl_.site + ": " + pgsql::describe(e).message);
  }
  // Taken back, but written by another member meanwhile (it took the device and handed it back).
  auto others = impl_.written_by_others({held_.begin(), held_.end()});
  if (!others) return tl::unexpected(others.error());
  for (const auto& d : *others) {
    if (auto st = release(d); !st) return st;
    impl_.committed.erase(d);
    impl_.lost.push_back(d);
  }
  return {};
}

Result<std::vector<std::string>> PgStore::Impl::Group::heartbeat() {
  if (left_) return error("PostgreSQL " + shown_ + ": this recorder has left the group");
  if (auto st = impl_.ensure(); !st) return tl::unexpected(st.error());
  try {
    pqxx::nontransaction n(*impl_.conn);
    n.exec_params0(kHeartbeatSql, impl_.site, options_.member_id, member_lock(impl_.site, options_.member_id),
                   host_name(), static_cast<std::int64_t>(getpid()), static_cast<std::int64_t>(options_.lease.count()));
    std::vector<std::string> out;
    for (const auto& row : n.exec_params(kMembersSql, impl_.site)) out.push_back(row[0].as<std::string>());
    std::sort(out.begin(), out.end());
    return out;
  } catch (const std::exception& e) {
    const auto f = pgsql::describe(e);
    impl_.lost_connection(f);
    return error("PostgreSQL " + shown_ + ": recorder heartbeat failed: " + f.message);
  }
}

Result<bool> PgStore::Impl::Group::claim(const std::string& device_id) {
  if (left_) return error("PostgreSQL " + shown_ + ": this recorder has left the group");
  if (held_.count(device_id)) return true;
  if (auto st = impl_.ensure(); !st) return tl::unexpected(st.error());
  try {
    pqxx::nontransaction n(*impl_.conn);
    const bool got = n.exec_params1("SELECT pg_try_advisory_lock(hashtextextended($1, 0))",
                                    device_lock(impl_.site, device_id))[0]
                         .as<bool>();
    if (got) {
      held_.insert(device_id);
      // What another writer stored of it since this connection last looked.
      impl_.refs.clear();
      impl_.blocks.forget();
    }
    return got;
  } catch (const std::exception& e) {
    const auto f = pgsql::describe(e);
    impl_.lost_connection(f);
    return error("PostgreSQL " + shown_ + ": cannot claim device " + device_id + ": " + f.message);
  }
}

Status PgStore::Impl::Group::release(const std::string& device_id) {
  auto it = held_.find(device_id);
  if (it == held_.end()) return {};
  impl_.committed.erase(device_id);
  if (impl_.broken || !impl_.conn || !impl_.conn->is_open()) {
    held_.erase(it);  // its lock went with the lost connection: not taken back at the reconnect
    return {};
  }
  try {
    pqxx::nontransaction n(*impl_.conn);
    n.exec_params1("SELECT pg_advisory_unlock(hashtextextended($1, 0))", device_lock(impl_.site, device_id));
    held_.erase(it);
    impl_.blocks.forget();  // its unmerged blocks are the next writer's to leave or merge
    return {};
  } catch (const std::exception& e) {
    const auto f = pgsql::describe(e);
    if (impl_.lost_connection(f)) {
      held_.erase(it);  // as above: gone with the connection
      return {};
    }
    return error("PostgreSQL " + shown_ + ": cannot release device " + device_id + ": " + f.message);
  }
}

Status PgStore::Impl::Group::leave() {
  if (left_) return {};
  if (impl_.broken || !impl_.conn || !impl_.conn->is_open()) {
    // Every lock went with the lost connection; the lease runs out on its own.
    held_.clear();
    left_ = true;
    return {};
  }
  try {
    pqxx::nontransaction n(*impl_.conn);
    n.exec_params0("DELETE FROM recorder_members WHERE site_id = $1 AND member_id = $2", impl_.site,
                   options_.member_id);
    n.exec("SELECT pg_advisory_unlock_all()");
    held_.clear();
    left_ = true;
    return {};
  } catch (const std::exception& e) {
    const auto f = pgsql::describe(e);
    if (impl_.lost_connection(f)) {
      held_.clear();
      left_ = true;
      return {};
    }
    return error("PostgreSQL " + shown_ + ": cannot leave the recorders of site " + impl_.site + ": " + f.message);
  }
}

std::optional<std::string> PgStore::Impl::Group::foreign_device(const WriteBatch& b) const {
  auto check = [&](std::string_view d) { return held_.count(d) == 0; };
  for (const auto& x : b.device_infos) if (check(x.device_id)) return x.device_id;
  for (const auto& x : b.device_progress) if (check(x.device_id)) return x.device_id;
  for (const auto& x : b.sessions) if (check(x.key.device_id)) return x.key.device_id;
  for (const auto& x : b.blocks) if (check(x.key.device_id)) return x.key.device_id;
  std::string_view last;  // samples come in runs of one device
  for (const auto& x : b.samples) {
    const auto d = x.device_id.view();
    if (d == last) continue;
    if (check(d)) return std::string(d);
    last = d;
  }
  for (const auto& x : b.events) if (check(x.device_id)) return x.device_id;
  for (const auto& x : b.faults) if (check(x.device_id)) return x.device_id;
  for (const auto& x : b.commands) if (check(x.device_id)) return x.device_id;
  for (const auto& x : b.prescriptions) if (check(x.device_id)) return x.device_id;
  for (const auto& x : b.gaps) if (check(x.device_id)) return x.device_id;
  for (const auto& x : b.summaries) if (check(x.key.device_id)) return x.key.device_id;
  return std::nullopt;
}

}  // namespace rehab::recording
