#include "device/canopen/config.hpp"

#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <memory>
#include <set>
#include <sstream>

#include "device/canopen/embedded_configs.hpp"
#include "device/core/document_limits.hpp"
#include "device/core/units.hpp"

namespace rehab::canopen {

namespace {

// Reads keys of one table, remembering which were used so that unknown
// (misspelt) keys are reported instead of silently ignored.
class Table {
 public:
  Table(const toml::table& t, std::string where) : t_(t), where_(std::move(where)) {}

  Status fail(const std::string& key, const std::string& what) const {
    return error(where_ + key + " " + what);
  }
  // Optional number (integer or float); `out` keeps its default when absent.
  Status number(const std::string& key, double& out, bool required = false) {
    used_.insert(key);
    const toml::node* n = t_.get(key);
    if (!n) return required ? fail(key, "is missing") : Status{};
    if (auto v = n->value<double>(); v && (n->is_integer() || n->is_floating_point())) {
      if (!std::isfinite(*v)) return fail(key, "must be a finite number");
      out = *v;
      return {};
    }
    return fail(key, "must be a number");
  }
  Status integer(const std::string& key, std::int64_t& out, bool required = false) {
    used_.insert(key);
    const toml::node* n = t_.get(key);
    if (!n) return required ? fail(key, "is missing") : Status{};
    if (!n->is_integer()) return fail(key, "must be an integer");
    out = *n->value<std::int64_t>();
    return {};
  }
  Status string(const std::string& key, std::string& out, bool required = false) {
    used_.insert(key);
    const toml::node* n = t_.get(key);
    if (!n) return required ? fail(key, "is missing") : Status{};
    if (!n->is_string()) return fail(key, "must be a string");
    out = *n->value<std::string>();
    return {};
  }
  bool has(const std::string& key) const { return t_.contains(key); }
  void use(const std::string& key) { used_.insert(key); }
  Status no_unknown_keys() const {
    for (const auto& [k, v] : t_) {
      const std::string key(k.str());
      if (!used_.count(key)) return error(where_ + "unknown key '" + key + "'");
    }
    return {};
  }

 private:
  const toml::table& t_;
  std::string where_;
  std::set<std::string> used_;
};

#define REHAB_TRY(expr)              \
  do {                               \
    if (auto _s = (expr); !_s) return tl::unexpected(_s.error()); \
  } while (0)

// The EDS files a configuration names, parsed once each.
struct EdsCache {
  std::string base_dir;  // directory of the bus file ("" = text without a file: built-in EDS only)
  std::map<std::string, std::shared_ptr<const Eds>> parsed;

  Result<std::shared_ptr<const Eds>> get(const std::string& name) {
    if (auto it = parsed.find(name); it != parsed.end()) return it->second;
    Result<Eds> e = error("");
    if (!base_dir.empty() || (!name.empty() && name.front() == '/')) {
      const std::string path = !name.empty() && name.front() == '/' ? name : base_dir + "/" + name;
      if (std::ifstream(path).good()) e = load_eds(path);
      else if (const auto text = embedded_eds(name); !text.empty()) e = parse_eds(text, name);
      else return error("eds '" + name + "': cannot read " + path);
    } else if (const auto text = embedded_eds(name); !text.empty()) {
      e = parse_eds(text, name);
    } else {
      return error("eds '" + name + "': not a built-in EDS, and this configuration has no directory to look in");
    }
    if (!e) return error("eds '" + name + "': " + e.error().message);
    auto p = std::make_shared<const Eds>(std::move(*e));
    parsed.emplace(name, p);
    return p;
  }
};

Result<DriveConfig> parse_drive(const toml::table& t, const std::string& where_in, const std::string& file,
                                const BusConfig& bus, EdsCache& eds) {
  std::string joint;
  {
    Table probe(t, where_in);
    (void)probe.string("joint", joint);
  }
  const std::string where = where_in + (joint.empty() ? "" : "'" + joint + "': ");
  Table tb(t, where);
  DriveConfig d;
  d.cycle_period = bus.sync_period;
  REHAB_TRY(tb.string("joint", d.joint, true));
  std::int64_t node = 0;
  REHAB_TRY(tb.integer("node_id", node, true));
  if (node < 1 || node > 127) return tl::unexpected(tb.fail("node_id", "must be 1..127").error());
  d.node = static_cast<NodeId>(node);
  std::string mode = "interpolated_position";
  REHAB_TRY(tb.string("mode", mode));
  const auto m = cia402::mode_from_string(mode);
  if (!m) {
    return tl::unexpected(tb.fail("mode", "must be interpolated_position, cyclic_sync_position, "
                                          "cyclic_sync_torque or profile_position (got '" + mode + "')")
                              .error());
  }
  d.mode = *m;
  std::string kind = "rotary";
  REHAB_TRY(tb.string("kind", kind));
  if (kind != "rotary" && kind != "linear") {
    return tl::unexpected(tb.fail("kind", "must be 'rotary' or 'linear' (got '" + kind + "')").error());
  }
  d.kind = kind == "linear" ? AxisKind::linear : AxisKind::rotary;
  const bool lin = d.kind == AxisKind::linear;

  REHAB_TRY(tb.number("counts_per_rev", d.counts_per_rev, true));
  REHAB_TRY(tb.number("gear_ratio", d.gear_ratio, true));
  std::int64_t dir = 1;
  REHAB_TRY(tb.integer("direction", dir));
  if (dir != 1 && dir != -1) return tl::unexpected(tb.fail("direction", "must be 1 or -1").error());
  d.direction = static_cast<int>(dir);
  REHAB_TRY(tb.number("rated_torque_Nm", d.rated_torque_Nm, true));

  // Unit-suffixed keys: the wrong family for the axis kind is an error, not ignored.
  const char* pos_unit = lin ? "_mm" : "_deg";
  const char* wrong_unit = lin ? "_deg" : "_mm";
  for (const char* base : {"position_min", "position_max", "offset", "sim_initial_position"}) {
    if (tb.has(std::string(base) + wrong_unit)) {
      return tl::unexpected(tb.fail(std::string(base) + wrong_unit,
                                    std::string("does not fit a ") + kind + " axis: use " + base + pos_unit)
                                .error());
    }
  }
  const double to_si = lin ? 1e-3 : kPi / 180.0;
  double pmin = d.position_min / to_si, pmax = d.position_max / to_si, vmax = 0, home_v = 0, offset = 0;
  REHAB_TRY(tb.number(std::string("position_min") + pos_unit, pmin, true));
  REHAB_TRY(tb.number(std::string("position_max") + pos_unit, pmax, true));
  REHAB_TRY(tb.number(std::string("offset") + pos_unit, offset));
  if (tb.has(std::string("sim_initial_position") + pos_unit)) {
    double init = 0;
    REHAB_TRY(tb.number(std::string("sim_initial_position") + pos_unit, init));
    d.sim_initial_position = init * to_si;
  }
  REHAB_TRY(tb.number(std::string("max_velocity") + pos_unit + "_s", vmax, true));
  home_v = vmax * 0.1;
  REHAB_TRY(tb.number(std::string("homing_velocity") + pos_unit + "_s", home_v));
  d.position_min = pmin * to_si;
  d.position_max = pmax * to_si;
  d.offset = offset * to_si;
  d.max_velocity = vmax * to_si;
  d.homing_velocity = home_v * to_si;
  if (lin) {
    double lead_mm = 0;
    REHAB_TRY(tb.number("lead_mm", lead_mm, true));
    d.lead_m = lead_mm * 1e-3;
    REHAB_TRY(tb.number("max_force_N", d.max_effort, true));
  } else {
    if (tb.has("lead_mm")) return tl::unexpected(tb.fail("lead_mm", "only applies to a linear axis").error());
    REHAB_TRY(tb.number("max_torque_Nm", d.max_effort, true));
  }
  std::int64_t hb = d.heartbeat_producer.count(), hbt = d.heartbeat_timeout.count(), ferr = 0, qso = 6, n2 = 1;
  std::int64_t mhbt = d.master_heartbeat_timeout.count();
  REHAB_TRY(tb.integer("master_heartbeat_timeout_ms", mhbt));
  if (mhbt < 0 || mhbt > 65535) return tl::unexpected(tb.fail("master_heartbeat_timeout_ms", "must be 0..65535").error());
  d.master_heartbeat_timeout = std::chrono::milliseconds(mhbt);
  REHAB_TRY(tb.integer("heartbeat_ms", hb));
  REHAB_TRY(tb.integer("heartbeat_timeout_ms", hbt));
  REHAB_TRY(tb.integer("following_error_counts", ferr));
  REHAB_TRY(tb.integer("quick_stop_option", qso));
  REHAB_TRY(tb.integer("tpdo2_every_n_sync", n2));
  if (hb < 1 || hb > 65535) return tl::unexpected(tb.fail("heartbeat_ms", "must be 1..65535").error());
  if (ferr < 0 || ferr > 0x7FFF'FFFF) return tl::unexpected(tb.fail("following_error_counts", "must be >= 0").error());
  if (qso < 0 || qso > 8) return tl::unexpected(tb.fail("quick_stop_option", "must be 0..8").error());
  if (n2 < 1 || n2 > 240) return tl::unexpected(tb.fail("tpdo2_every_n_sync", "must be 1..240").error());
  d.heartbeat_producer = std::chrono::milliseconds(hb);
  d.heartbeat_timeout = std::chrono::milliseconds(hbt);
  d.following_error_window_counts = static_cast<std::uint32_t>(ferr);
  d.quick_stop_option = static_cast<std::int16_t>(qso);
  d.tpdo2_every_n_sync = static_cast<std::uint8_t>(n2);
  std::string eds_name;
  REHAB_TRY(tb.string("eds", eds_name));
  if (tb.has("eds")) {
    auto e = eds.get(eds_name);
    if (!e) return error(where + e.error().message);
    d.eds = *e;
  }
  REHAB_TRY(tb.no_unknown_keys());
  if (auto ok = validate(d); !ok) return error(file + ok.error().message);
  return d;
}

}  // namespace

double estimated_bus_load(const BusConfig& cfg) noexcept {
  // Standard data frame: 47 bits of overhead + 8 per data byte (no stuffing).
  auto bits = [](double bytes) { return 47.0 + 8.0 * bytes; };
  double per_period = bits(0);  // SYNC
  for (const auto& d : cfg.drives) {
    // RPDO1: controlword + torque (CST) / + position (IP, PP); CSP: position + velocity offset.
    per_period += bits(d.mode == cia402::Mode::cyclic_sync_torque ? 4 : d.mode == cia402::Mode::cyclic_sync_position ? 8 : 6);
    per_period += bits(8);                                                    // TPDO1
    per_period += bits(5) / d.tpdo2_every_n_sync;                             // TPDO2
  }
  const double period_s = static_cast<double>(cfg.sync_period.count()) * 1e-6;
  return per_period / period_s / cfg.bitrate;
}

void use_torque_drives(BusConfig& cfg) noexcept {
  for (auto& d : cfg.drives) {
    d.mode = cia402::Mode::cyclic_sync_torque;
    d.tpdo2_every_n_sync = std::min(d.tpdo2_every_n_sync, kMaxCstTpdo2EveryNSync);
  }
}

Result<BusConfig> parse_bus_config(std::string_view text, std::string_view source, std::string_view base_dir) {
  const std::string src(source);
  // Limits before toml++: its tables are built and destroyed by recursion.
  if (auto lim = doc::check_toml(text, doc::kConfigFile); !lim) return error(src + ": " + lim.error().describe());
  EdsCache eds{std::string(base_dir), {}};
  toml::table root;
  try {
    root = toml::parse(text, src);
  } catch (const toml::parse_error& e) {
    std::ostringstream os;
    os << src << ":" << e.source().begin.line << ":" << e.source().begin.column << ": " << e.description();
    return error(os.str());
  }
  BusConfig cfg;
  Table top(root, src + ": ");
  REHAB_TRY(top.string("robot", cfg.robot));
  top.use("bus");
  top.use("drive");
  if (root.contains("bus")) {
    const toml::table* bus = root["bus"].as_table();
    if (!bus) return error(src + ": bus must be a table ([bus])");
    Table b(*bus, src + ": [bus] ");
    REHAB_TRY(b.string("interface", cfg.interface));
    if (cfg.interface.empty()) return error(src + ": [bus] interface must not be empty");
    std::int64_t bitrate = cfg.bitrate, sdo_ms = cfg.sdo_timeout.count(), boot_ms = cfg.boot_timeout.count();
    double sync_ms = 1.0;
    REHAB_TRY(b.integer("bitrate", bitrate));
    REHAB_TRY(b.number("sync_period_ms", sync_ms));
    REHAB_TRY(b.integer("sdo_timeout_ms", sdo_ms));
    REHAB_TRY(b.integer("boot_timeout_ms", boot_ms));
    std::int64_t master_id = cfg.master_node_id, master_hb = cfg.master_heartbeat.count();
    REHAB_TRY(b.integer("master_node_id", master_id));
    REHAB_TRY(b.integer("master_heartbeat_ms", master_hb));
    if (master_id < 1 || master_id > 127) return error(src + ": [bus] master_node_id must be 1..127");
    if (master_hb < 1 || master_hb > 65535) return error(src + ": [bus] master_heartbeat_ms must be 1..65535");
    cfg.master_node_id = static_cast<NodeId>(master_id);
    cfg.master_heartbeat = std::chrono::milliseconds(master_hb);
    REHAB_TRY(b.no_unknown_keys());
    if (bitrate < 10'000 || bitrate > 1'000'000) return error(src + ": [bus] bitrate must be 10000..1000000 bit/s");
    if (sync_ms < 0.1 || sync_ms > 255) return error(src + ": [bus] sync_period_ms must be 0.1..255");
    if (sdo_ms < 1 || sdo_ms > 10'000) return error(src + ": [bus] sdo_timeout_ms must be 1..10000");
    if (boot_ms < 1 || boot_ms > 60'000) return error(src + ": [bus] boot_timeout_ms must be 1..60000");
    cfg.bitrate = static_cast<std::uint32_t>(bitrate);
    cfg.sync_period = std::chrono::microseconds(std::lround(sync_ms * 1000.0));
    cfg.sdo_timeout = std::chrono::milliseconds(sdo_ms);
    cfg.boot_timeout = std::chrono::milliseconds(boot_ms);
  }
  const toml::array* drives = root["drive"].as_array();
  if (!drives || drives->empty()) return error(src + ": no [[drive]] tables");
  std::set<int> nodes;
  std::set<std::string> joints;
  for (std::size_t i = 0; i < drives->size(); ++i) {
    const std::string where = src + ": drive[" + std::to_string(i + 1) + "] ";
    const toml::table* t = (*drives)[i].as_table();
    if (!t) return error(where + "must be a table ([[drive]])");
    auto d = parse_drive(*t, where, src + ": ", cfg, eds);
    if (!d) return tl::unexpected(d.error());
    if (!nodes.insert(d->node).second) return error(where + "node_id " + std::to_string(d->node) + " used twice");
    if (d->node == cfg.master_node_id) return error(where + "node_id " + std::to_string(d->node) + " is the master's ([bus] master_node_id)");
    if (d->master_heartbeat_timeout.count() > 0 && d->master_heartbeat_timeout <= cfg.master_heartbeat) {
      return error(where + "master_heartbeat_timeout_ms must exceed [bus] master_heartbeat_ms");
    }
    if (!joints.insert(d->joint).second) return error(where + "joint '" + d->joint + "' used twice");
    cfg.drives.push_back(std::move(*d));
  }
  REHAB_TRY(top.no_unknown_keys());
  const double load = estimated_bus_load(cfg);
  if (load > 0.85) {
    return error(src + ": [bus] estimated cyclic bus load " + std::to_string(static_cast<int>(std::lround(load * 100))) +
                 "% exceeds 85% of " + std::to_string(cfg.bitrate) +
                 " bit/s: raise sync_period_ms or tpdo2_every_n_sync, or lower the number of drives");
  }
  return cfg;
}

#undef REHAB_TRY

Result<BusConfig> load_bus_config(const std::string& path) {
  auto text = doc::read_file(path, doc::kConfigFile.max_bytes, "CANopen configuration");
  if (!text) return tl::unexpected(text.error());
  const auto slash = path.find_last_of('/');
  return parse_bus_config(*text, slash == std::string::npos ? path : path.substr(slash + 1),
                          slash == std::string::npos ? std::string(".") : path.substr(0, slash));
}

}  // namespace rehab::canopen
