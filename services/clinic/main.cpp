// rehab-clinic: the clinic-side prescription manager.
//
//   rehab-clinic [--config FILE] [--db PATH] [--site-db PATH] [--time-zone IANA-NAME] [--listen H] [--port N] [--web-dir DIR]
//                [--tls-cert FILE --tls-key FILE] [--allow-remote [--insecure-http]]
//                [--allowed-host NAME]... [--dds on|off] [--dds-domain N] [--dds-profile NAME] ...
//
// Serves the HTTP JSON API and the web console (127.0.0.1:8470 by default;
// HTTPS with --tls-cert/--tls-key, required with --allow-remote unless
// --insecure-http),
// publishes active prescriptions over DDS and follows acknowledgements,
// device info and state, and session summaries. Stops cleanly on SIGINT or
// SIGTERM. Exit codes (device/cli/options.hpp): 0 stopped normally, 64 bad
// option or configuration, 3 database cannot be opened or migrated, 4 HTTP
// port unavailable, 5 DDS cannot start, 6 bootstrap failed, 70 internal
// error (an exception, one line on stderr).
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <atomic>
#include <fstream>
#include <memory>
#include <iostream>
#include <map>
#include <set>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <toml++/toml.h>

#include "clinic/pgsql/uri.hpp"
#include "device/core/civil_zone.hpp"
#include "clinic/prescription/pg_store.hpp"
#include "clinic/prescription/sqlite_store.hpp"
#include "clinic/stores/open.hpp"
#include "device/core/file_mode.hpp"
#include "device/core/document_limits.hpp"
#include "clinic/api/api.hpp"
#include "clinic/service/core.hpp"
#include "clinic/dds/dds_link.hpp"
#include "clinic/web/http_server.hpp"
#include "device/http/boundary.hpp"
#include "device/http/bounded_server.hpp"
#include "device/cli/options.hpp"
#include "device/core/log.hpp"
#include "device/core/main_guard.hpp"
#include "device/core/version.hpp"
#include "device/service/watchdog.hpp"

namespace {

using namespace rehab;
using namespace rehab::clinic;

struct Config {
  std::string db = prescription::default_clinic_database();
  std::string site_db;  // the recorder's site database (sessions, results); empty: none
  std::string host = "127.0.0.1";
  int port = 8470;
  bool allow_remote = false;
  bool insecure_http = false;
  std::string tls_cert;
  std::string tls_key;
  std::string web_dir;
  std::vector<std::string> allowed_hosts;
  int http_threads = 64;
  bool dds = true;
  int dds_domain = 0;
  std::string dds_profile = "rehab_local";
  std::string dds_profiles_file;
  std::string participant_id = "clinic";
  int heartbeat_ms = 100;
  int session_idle_min = 30;
  int session_hours = 12;
  std::string password_cost = "interactive";
  std::string bootstrap_admin;
  std::string bootstrap_password_file;
  std::string time_zone;  // "": the host's (/etc/localtime), else UTC
};

[[noreturn]] void die(int code, const std::string& m) {
  log::error("%s", m.c_str());
  std::exit(code);
}

// Reads a TOML configuration; every key is checked (unknown ones are errors).
void load_config(const std::string& path, Config& c) {
  // Bounded and checked before toml++ sees it (doc::kConfigFile): its tables
  // are built and destroyed by recursion.
  auto text = doc::read_file(path, doc::kConfigFile.max_bytes, "config");
  if (!text) die(cli::kUsage, text.error().message);
  if (auto lim = doc::check_toml(*text, doc::kConfigFile); !lim) die(cli::kUsage, "config " + path + ": " + lim.error().describe());
  toml::table t;
  try {
    t = toml::parse(*text, path);
  } catch (const toml::parse_error& e) {
    die(cli::kUsage, "config " + path + " line " + std::to_string(e.source().begin.line) + ": " + std::string(e.description()));
  }
  auto bad = [&](const std::string& key, const std::string& what) { die(cli::kUsage, "config " + path + ": " + key + " " + what); };
  auto str = [&](const toml::node_view<toml::node>& n, const std::string& key, std::string& out) {
    if (!n) return;
    if (!n.is_string()) bad(key, "must be a string");
    out = *n.value<std::string>();
  };
  auto integer = [&](const toml::node_view<toml::node>& n, const std::string& key, int& out, int lo, int hi) {
    if (!n) return;
    if (!n.is_integer()) bad(key, "must be a whole number");
    const auto v = *n.value<std::int64_t>();
    if (v < lo || v > hi) bad(key, "must lie in " + std::to_string(lo) + ".." + std::to_string(hi));
    out = static_cast<int>(v);
  };
  auto boolean = [&](const toml::node_view<toml::node>& n, const std::string& key, bool& out) {
    if (!n) return;
    if (!n.is_boolean()) bad(key, "must be true or false");
    out = *n.value<bool>();
  };
  const std::map<std::string, std::set<std::string>> known = {
      {"database", {"path", "site"}},
      {"http", {"host", "port", "allow_remote", "insecure_http", "tls_cert", "tls_key", "web_dir", "threads",
                "allowed_hosts"}},
      {"dds", {"enabled", "domain", "profile", "profiles_file", "participant_id", "heartbeat_ms"}},
      {"sessions", {"idle_minutes", "lifetime_hours"}},
      {"security", {"password_cost"}},
      {"clinic", {"time_zone"}}};
  for (const auto& [k, v] : t) {
    auto it = known.find(std::string(k.str()));
    if (it == known.end()) bad(std::string(k.str()), "is not a known section (database, http, dds, sessions, security, clinic)");
    if (!v.is_table()) bad(std::string(k.str()), "must be a table");
    for (const auto& [k2, v2] : *v.as_table())
      if (it->second.count(std::string(k2.str())) == 0u)
        bad(std::string(k.str()) + "." + std::string(k2.str()), "is not a known key");
  }
  str(t["database"]["path"], "database.path", c.db);
  str(t["database"]["site"], "database.site", c.site_db);
  str(t["http"]["host"], "http.host", c.host);
  integer(t["http"]["port"], "http.port", c.port, 0, 65535);
  boolean(t["http"]["allow_remote"], "http.allow_remote", c.allow_remote);
  boolean(t["http"]["insecure_http"], "http.insecure_http", c.insecure_http);
  str(t["http"]["tls_cert"], "http.tls_cert", c.tls_cert);
  str(t["http"]["tls_key"], "http.tls_key", c.tls_key);
  str(t["http"]["web_dir"], "http.web_dir", c.web_dir);
  integer(t["http"]["threads"], "http.threads", c.http_threads, 1, 1024);
  if (auto n = t["http"]["allowed_hosts"]; n) {
    const toml::array* a = n.as_array();
    if (a == nullptr) bad("http.allowed_hosts", "must be an array of strings");
    for (const auto& e : *a) {
      if (!e.is_string()) bad("http.allowed_hosts", "must be an array of strings");
      c.allowed_hosts.push_back(*e.value<std::string>());
    }
  }
  boolean(t["dds"]["enabled"], "dds.enabled", c.dds);
  integer(t["dds"]["domain"], "dds.domain", c.dds_domain, 0, 232);
  str(t["dds"]["profile"], "dds.profile", c.dds_profile);
  str(t["dds"]["profiles_file"], "dds.profiles_file", c.dds_profiles_file);
  str(t["dds"]["participant_id"], "dds.participant_id", c.participant_id);
  integer(t["dds"]["heartbeat_ms"], "dds.heartbeat_ms", c.heartbeat_ms, 10, 10000);
  integer(t["sessions"]["idle_minutes"], "sessions.idle_minutes", c.session_idle_min, 1, 24 * 60);
  integer(t["sessions"]["lifetime_hours"], "sessions.lifetime_hours", c.session_hours, 1, 24 * 7);
  str(t["security"]["password_cost"], "security.password_cost", c.password_cost);
  str(t["clinic"]["time_zone"], "clinic.time_zone", c.time_zone);
}

std::string read_secret_file(const std::string& path) {
  std::ifstream f(path);
  if (!f) die(cli::kUsage, "cannot read " + path);
  if (const auto w = files::readable_by_others(path); !w.empty()) log::warning("%s", w.c_str());
  std::string s;
  std::getline(f, s);
  return s;
}

}  // namespace

static int run_main(int argc, char** argv) {
  log::init("rehab-clinic", log::Style::kService);  // the configuration's errors are logged
  Config c;
  // The configuration file is read first; options given on the command line
  // override its values (CLI11 keeps a bound variable's value as default).
  std::string config_file;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--config" && i + 1 < argc) config_file = argv[i + 1];
    if (a.rfind("--config=", 0) == 0) config_file = a.substr(9);
  }
  if (!config_file.empty()) load_config(config_file, c);

  CLI::App app2{"rehab-clinic: RehabLink prescription manager (HTTP API, web console, DDS)"};
  app2.set_version_flag("--version", rehab::version::line("rehab-clinic"));
  cli::Style style(app2, "rehab-clinic", log::Style::kService,
                   "  3   the database cannot be opened or migrated\n"
                   "  4   the HTTP port is unavailable\n"
                   "  5   DDS cannot start\n"
                   "  6   the bootstrap admin cannot be created\n");
  app2.add_option("--config", config_file, "TOML configuration file; options given here override it");
  style.db(app2, c.db, "clinic database: a SQLite file, or postgresql://user@host/db[?site=ID] (PostgreSQL)")
      ->capture_default_str();
  app2.add_option("--site-db", c.site_db,
                  "the site database the recorder writes, read-only, for the sessions and results of /api/sessions "
                  "and the console: a SQLite file or postgresql://user@host/db[?site=ID] (default: none)");
  app2.add_option("--time-zone", c.time_zone,
                  "the clinic's IANA time zone (e.g. Europe/Rome): the local day of patients without a zone of "
                  "their own; default: the host's zone, else UTC");
  style.listen(app2, c.host, "address to listen on (loopback unless --allow-remote)", {"--host"});
  app2.add_option("--port", c.port, "HTTP port (0: any free port)")->check(CLI::Range(0, 65535))->capture_default_str();
  app2.add_flag("--allow-remote", c.allow_remote,
                "allow a non-loopback listen address (needs --tls-cert/--tls-key, or --insecure-http)");
  app2.add_option("--tls-cert", c.tls_cert,
                  "serve HTTPS with this certificate (PEM, the server's first, then its CA chain; rehab-pki web)");
  app2.add_option("--tls-key", c.tls_key,
                  "the certificate's private key (PEM, unencrypted, mode 0600: a key others may read is refused)");
  app2.add_flag("--insecure-http", c.insecure_http,
                "with --allow-remote: serve plain HTTP all the same (a TLS proxy in front, or a trusted network)");
  app2.add_option("--web-dir", c.web_dir, "serve the web console from this directory instead of the embedded copy");
  app2.add_option("--http-threads", c.http_threads,
                  "HTTP connections served at once, one thread each (more are answered 503)")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  std::vector<std::string> allowed_hosts_cli;
  app2.add_option("--allowed-host", allowed_hosts_cli,
                  "a Host header value to answer besides the listen address (and localhost/127.0.0.1/[::1] when "
                  "it is loopback): NAME (any port, e.g. behind a TLS proxy) or NAME:PORT; repeatable. Other "
                  "Host values are answered 421 (DNS rebinding)");
  std::string dds_flag = c.dds ? "on" : "off";
  app2.add_option("--dds", dds_flag, "DDS link on or off (off: API and console only)")
      ->check(CLI::IsMember({"on", "off"}))
      ->capture_default_str();
  style.dds_domain(app2, c.dds_domain);
  style.dds_profile(app2, c.dds_profile);
  app2.add_option("--dds-profiles-file", c.dds_profiles_file, "Fast DDS XML profiles (default: $REHAB_DDS_PROFILES, else <executable dir>/../share/rehablink/rehab_profiles.xml, else /etc/rehablink/rehab_profiles.xml)");
  app2.add_option("--participant-id", c.participant_id, "Heartbeat participant id (<= 32 characters)")->capture_default_str();
  app2.add_option("--heartbeat-ms", c.heartbeat_ms, "Heartbeat period in ms")->check(CLI::Range(10, 10000))->capture_default_str();
  app2.add_option("--session-idle-min", c.session_idle_min, "login sessions expire after this many idle minutes")
      ->check(CLI::Range(1, 24 * 60))
      ->capture_default_str();
  app2.add_option("--session-hours", c.session_hours, "login sessions expire after this many hours in any case")
      ->check(CLI::Range(1, 24 * 7))
      ->capture_default_str();
  app2.add_option("--password-cost", c.password_cost, "Argon2id cost for new password hashes")
      ->check(CLI::IsMember({"interactive", "moderate", "sensitive"}))
      ->capture_default_str();
  app2.add_option("--bootstrap-admin", c.bootstrap_admin,
                  "create this admin when the database has no therapist (password: $REHAB_BOOTSTRAP_PASSWORD or "
                  "--bootstrap-password-file)");
  app2.add_option("--bootstrap-password-file", c.bootstrap_password_file, "file whose first line is the admin password")
      ->check(CLI::ExistingFile);
  if (auto rc = style.parse(argc, argv)) return *rc;
  c.dds = dds_flag == "on";
  c.allowed_hosts.insert(c.allowed_hosts.end(), allowed_hosts_cli.begin(), allowed_hosts_cli.end());
  for (const auto& h : c.allowed_hosts)
    if (auto why = http::check_host_name(h); !why.empty()) die(cli::kUsage, "--allowed-host " + why);

  TimeZone clinic_zone = TimeZone::host();
  if (!c.time_zone.empty()) {
    auto z = TimeZone::named(c.time_zone, "--time-zone (clinic.time_zone)");
    if (!z) die(cli::kUsage, z.error().message);
    clinic_zone = *z;
  }

  HashCost cost = HashCost::kInteractive;
  if (c.password_cost == "moderate") cost = HashCost::kModerate;
  if (c.password_cost == "sensitive") cost = HashCost::kSensitive;
  if (c.password_cost != "interactive" && c.password_cost != "moderate" && c.password_cost != "sensitive")
    die(cli::kUsage, "password cost must be interactive, moderate or sensitive, got " + c.password_cost);
  if (c.tls_cert.empty() != c.tls_key.empty())
    die(cli::kUsage, c.tls_cert.empty() ? "--tls-key needs --tls-cert FILE" : "--tls-cert needs --tls-key FILE");
  HttpServerOptions ho;
  ho.host = c.host;
  ho.port = c.port;
  ho.allow_remote = c.allow_remote;
  ho.insecure_http = c.insecure_http;
  ho.tls_cert_file = c.tls_cert;
  ho.tls_key_file = c.tls_key;
  ho.web_dir = c.web_dir;
  ho.allowed_hosts = c.allowed_hosts;
  ho.threads = c.http_threads;
  if (auto why = check_listen_policy(ho); !why.empty()) die(cli::kUsage, why);
  // The certificate and key are checked before the database is touched (the server loads them again).
  if (!c.tls_cert.empty())
    if (auto tls = http::TlsContext::load(c.tls_cert, c.tls_key); !tls) die(cli::kUsage, tls.error().message);

  // SIGINT/SIGTERM are taken by sigwait below; block them in every thread.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  // --db postgresql://... selects the PostgreSQL store (multi-site clinics); anything else is a SQLite file.
  const std::string db_shown = pgsql::is_postgres_uri(c.db) ? pgsql::redact_uri(c.db) : c.db;
  std::unique_ptr<prescription::ClinicStore> clinic_store;
  if (pgsql::is_postgres_uri(c.db)) {
    auto pg = prescription::PgClinicStore::open(c.db);
    if (!pg) die(3, pg.error().message);
    clinic_store = std::move(*pg);
  } else {
    auto store = prescription::SqliteClinicStore::open(c.db);
    if (!store) die(3, store.error().message);
    if (!(*store)->backup_path().empty())
      log::notice("migrated %s to schema version %d (backup: %s)", c.db.c_str(),
                   (*store)->schema_version(), (*store)->backup_path().c_str());
    for (const auto& m : (*store)->restricted_modes()) log::warning("%s", m.c_str());
    clinic_store = std::move(*store);
  }
  CoreOptions co;
  co.hash_cost = cost;
  co.session_idle = std::chrono::minutes(c.session_idle_min);
  co.session_lifetime = std::chrono::hours(c.session_hours);
  co.time_zone = clinic_zone;
  ClinicCore core(std::move(clinic_store), co);

  if (!c.site_db.empty()) {
    // Each request opens its own read-only connection. Until one open has
    // passed the file's checks (quick_check included) every open makes
    // them, afterwards they are skipped (O(file size)). A file the recorder
    // has not created or filled yet, or one that fails a check, is a
    // warning here and a 503 naming the reason on the session routes.
    auto checked = std::make_shared<std::atomic<bool>>(false);
    auto open_site = [db = c.site_db, checked] {
      auto s = stores::open_session_store(db, {.read_only = true, .quick_check = !checked->load()});
      if (s) checked->store(true);
      return s;
    };
    if (auto s = open_site(); !s)
      log::warning("site database: %s (the session routes answer 503 until it can be read)",
                   s.error().message.c_str());
    core.sessions().attach(open_site);
  }

  if (!c.bootstrap_admin.empty()) {
    std::string pw;
    if (!c.bootstrap_password_file.empty()) {
      pw = read_secret_file(c.bootstrap_password_file);
    } else if (const char* e = std::getenv("REHAB_BOOTSTRAP_PASSWORD")) {
      pw = e;
    } else {
      die(6, "--bootstrap-admin needs a password: set REHAB_BOOTSTRAP_PASSWORD or --bootstrap-password-file");
    }
    auto made = core.auth().bootstrap_admin(c.bootstrap_admin, c.bootstrap_admin, pw);
    if (!made) die(6, "cannot create admin " + c.bootstrap_admin + ": " + made.error().message);
    if (*made) log::notice("created admin therapist %s", c.bootstrap_admin.c_str());
  }

  std::unique_ptr<DdsLink> link;
  if (c.dds) {
    DdsLinkOptions lo;
    lo.participant.domain_id = c.dds_domain;
    lo.participant.profile = c.dds_profile;
    lo.participant.profiles_file = c.dds_profiles_file;
    lo.participant_id = c.participant_id;
    lo.heartbeat_period = std::chrono::milliseconds(c.heartbeat_ms);
    auto l = DdsLink::start(core, lo);
    if (!l) die(5, "DDS: " + l.error().message);
    link = std::move(*l);
  } else {
    core.fleet().set_link_state(false, "disabled (--dds off)");
  }

  ApiRouter router(core);
  auto http = HttpServer::start(router, ho);
  if (!http) die(4, http.error().message);
  std::printf("rehab-clinic: listening on %s://%s:%d (database %s, schema v%d, site database %s, DDS %s)\n",
              (*http)->tls() ? "https" : "http", c.host.c_str(), (*http)->port(), db_shown.c_str(),
              core.schema_version(), c.site_db.empty() ? "none" : stores::shown(c.site_db).c_str(),
              c.dds ? ("domain " + std::to_string(c.dds_domain) + " profile " + c.dds_profile).c_str() : "off");
  log::info("answering HTTP requests for Host %s", (*http)->allowed_hosts().c_str());
  std::fflush(stdout);
  // systemd (Type=notify): the database is open, DDS started, the API listens.
  rehab::device::sd_notify_message("READY=1");

  int sig = 0;
  sigwait(&stop_signals, &sig);
  log::notice("%s received, stopping", sig == SIGINT ? "SIGINT" : "SIGTERM");
  http->reset();
  link.reset();
  return 0;
}

int main(int argc, char** argv) {
  return rehab::guarded_main("rehab-clinic", [&] { return run_main(argc, argv); });
}
