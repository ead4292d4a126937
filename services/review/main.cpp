// rehab-review: review recorded sessions from the site database.
//
//   rehab-review sessions [--patient P] [--device-id D] [--from DATE] [--to DATE]
//   rehab-review show SESSION
//   rehab-review compare S1 S2
//   rehab-review trend --patient P
//   rehab-review export SESSION (--csv FILE | --mcap FILE)
//   rehab-review report (SESSION | --patient P) --out FILE.html
// Every command takes --db FILE-or-URI (a SQLite file, default $REHAB_DATA_DIR/site.db, else
// /var/lib/rehablink/site/site.db; or postgresql://...) and --json. The database is opened read-only
// and never modified. SESSION is a session id, or DEVICE/SESSION when the
// same id exists on several devices.
// Exit codes (device/cli/options.hpp): 0 ok, 64 usage, 2 not found, 3 database cannot be read,
// 4 output cannot be written, 70 internal error (an exception, one line on stderr).
#include <cstdio>
#include <iostream>
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

#include "clinic/recording/sqlite_store.hpp"
#include "clinic/stores/open.hpp"
#include "clinic/review/review.hpp"
#include "device/cli/options.hpp"
#include "device/core/log.hpp"
#include "device/core/main_guard.hpp"
#include "device/core/version.hpp"

using namespace rehab;
using namespace rehab::review;

namespace {

struct Common {
  std::string db;
  bool json = false;
};

void add_common(cli::Style& style, CLI::App* cmd, Common& c) {
  style.db(*cmd, c.db,
           "site database: a SQLite file (default: $REHAB_DATA_DIR/site.db or /var/lib/rehablink/site/site.db) "
           "or postgresql://user@host/db[?site=ID]");
  style.json(*cmd, c.json, "print JSON (SI units) instead of text");
}

int report_error(const ReviewError& e) {
  log::error("%s", e.message.c_str());
  return static_cast<int>(e.kind);
}

}  // namespace

static int run_main(int argc, char** argv) {
  CLI::App app{"rehab-review: review recorded rehabilitation sessions (read-only)"};
  app.set_version_flag("--version", rehab::version::line("rehab-review"));
  cli::Style style(app, "rehab-review", log::Style::kTool,
                   "  2   not found: no such session or patient\n"
                   "  3   the database cannot be read\n"
                   "  4   the output cannot be written\n");
  app.require_subcommand(1);
  Common common;
  common.db = recording::default_site_database();
  add_common(style, &app, common);

  auto* sessions = app.add_subcommand("sessions", "list sessions");
  std::optional<std::string> patient, device, from, to;
  sessions->add_option("--patient", patient, "patient id");
  style.device_id(*sessions, device, "device id", {"--device"});
  sessions->add_option("--from", from, "started on or after DATE (YYYY-MM-DD or YYYY-MM-DDTHH:MM:SSZ, UTC)");
  sessions->add_option("--to", to, "started on or before DATE (a plain date includes the whole day)");
  add_common(style, sessions, common);

  auto* show = app.add_subcommand("show", "show a session's metrics, blocks, faults and gaps");
  std::string session_a, session_b;
  show->add_option("SESSION", session_a, "session id or DEVICE/SESSION")->required();
  style.device_id(*show, device, "device id, when the session id exists on several devices", {"--device"});
  add_common(style, show, common);

  auto* compare = app.add_subcommand("compare", "compare the metrics of two sessions");
  compare->add_option("S1", session_a, "first session")->required();
  compare->add_option("S2", session_b, "second session")->required();
  add_common(style, compare, common);

  auto* trend = app.add_subcommand("trend", "a patient's metrics over time");
  std::string trend_patient;
  trend->add_option("--patient", trend_patient, "patient id")->required();
  add_common(style, trend, common);

  auto* exp = app.add_subcommand("export", "export a session to CSV or MCAP");
  std::string csv, mcap;
  exp->add_option("SESSION", session_a, "session id or DEVICE/SESSION")->required();
  auto* csv_opt = exp->add_option("--csv", csv, "write the state samples as CSV");
  auto* mcap_opt = exp->add_option("--mcap", mcap, "write state, events, faults and gaps as MCAP (Foxglove)");
  csv_opt->excludes(mcap_opt);
  add_common(style, exp, common);

  auto* rep = app.add_subcommand("report", "write a self-contained HTML report of a session or a patient");
  std::string out;
  std::optional<std::string> rep_session, rep_patient;
  auto* rs = rep->add_option("SESSION", rep_session, "session id or DEVICE/SESSION");
  auto* rp = rep->add_option("--patient", rep_patient, "patient id (report over all sessions)");
  rs->excludes(rp);
  rep->add_option("--out", out, "output HTML file")->required();
  add_common(style, rep, common);

  if (argc > 1 && argv[1][0] != '-') {
    const std::string first = argv[1];
    bool known = false;
    for (const auto* sub : app.get_subcommands({})) known |= sub->get_name() == first;
    if (!known) {
      return style.usage_error("unknown command '" + first +
                               "' (commands: sessions, show, compare, trend, export, report; see --help)");
    }
  }
  if (auto rc = style.parse(argc, argv)) return *rc;
  if (exp->parsed() && csv.empty() && mcap.empty()) return style.usage_error("export needs --csv FILE or --mcap FILE");
  if (rep->parsed() && !rep_session && !rep_patient) return style.usage_error("report needs SESSION or --patient P");

  // A SQLite file or a postgresql:// URI; read-only either way.
  auto opened = stores::open_session_store(common.db, {.read_only = true});
  if (!opened) {
    log::error("%s", opened.error().message.c_str());
    return static_cast<int>(ErrorKind::kDatabase);
  }
  auto& store = **opened;

  auto print = [&](const nlohmann::json& j, std::string (*text)(const nlohmann::json&)) {
    if (common.json) {
      std::cout << j.dump(2) << "\n";
    } else {
      std::cout << text(j);
    }
    return 0;
  };

  if (sessions->parsed()) {
    recording::SessionFilter f;
    f.patient_id = patient;
    f.device_id = device;
    if (from) {
      auto t = parse_date(*from, false);
      if (!t) return report_error(t.error());
      f.from_utc_ns = *t;
    }
    if (to) {
      auto t = parse_date(*to, true);
      if (!t) return report_error(t.error());
      f.to_utc_ns = *t;
    }
    auto j = list_sessions(store, f);
    if (!j) return report_error(j.error());
    return print(*j, sessions_text);
  }
  if (show->parsed()) {
    auto s = resolve_session(store, session_a, device);
    if (!s) return report_error(s.error());
    auto j = show_session(store, *s);
    if (!j) return report_error(j.error());
    return print(*j, show_text);
  }
  if (compare->parsed()) {
    auto a = resolve_session(store, session_a);
    if (!a) return report_error(a.error());
    auto b = resolve_session(store, session_b);
    if (!b) return report_error(b.error());
    auto j = compare_sessions(store, *a, *b);
    if (!j) return report_error(j.error());
    return print(*j, compare_text);
  }
  if (trend->parsed()) {
    auto j = patient_trend(store, trend_patient);
    if (!j) return report_error(j.error());
    return print(*j, trend_text);
  }
  if (exp->parsed()) {
    auto s = resolve_session(store, session_a);
    if (!s) return report_error(s.error());
    const bool as_csv = !csv.empty();
    const std::string& file = as_csv ? csv : mcap;
    auto n = as_csv ? export_csv(store, *s, file) : export_mcap(store, *s, file);
    if (!n) return report_error(n.error());
    const nlohmann::json j = {{"file", file}, {"format", as_csv ? "csv" : "mcap"}, {as_csv ? "rows" : "messages", *n}};
    if (common.json) {
      std::cout << j.dump(2) << "\n";
    } else {
      std::cout << "wrote " << *n << (as_csv ? " rows" : " messages") << " to " << file << "\n";
    }
    return 0;
  }
  if (rep->parsed()) {
    ReviewResult<void> r;
    if (rep_session) {
      auto s = resolve_session(store, *rep_session);
      if (!s) return report_error(s.error());
      r = report_session(store, *s, out);
    } else {
      r = report_patient(store, *rep_patient, out);
    }
    if (!r) return report_error(r.error());
    if (common.json) {
      std::cout << nlohmann::json({{"file", out}}).dump(2) << "\n";
    } else {
      std::cout << "wrote " << out << "\n";
    }
    return 0;
  }
  return cli::kUsage;
}

int main(int argc, char** argv) {
  return rehab::guarded_main("rehab-review", [&] { return run_main(argc, argv); });
}
