// rehab-console: the therapists' command line for rehab-clinic.
//
// It talks to the same HTTP JSON API as the web console (--server, default
// http://127.0.0.1:8470), or with --db directly to a clinic database
// in-process (same API code; file access to the database acts as admin).
// Every command has --help; --json prints the API's JSON. Exit codes
// (device/cli/options.hpp: the shared ones, 3..9 the console's own):
//   0 ok                 5 not found (404)
//  64 usage error        6 prescription validation failed (422); calibrate
//  70 internal error       --wait: the fit failed or was refused
//                        7 conflict: stale version, assignment (409); calibration
//                          accept --wait: the device refused the calibration
//   3 server unreachable 8 bad input: unreadable or malformed request (400/413/415)
//   4 not logged in, not allowed or locked out (401/403/429)
//   9 server error (5xx)
// A plan file is checked before it is sent (clinic/console/plan_file.hpp):
// unreadable or too large exits 8, malformed (not UTF-8, too deep, a number
// beyond double range, a syntax error) exits 6, naming line and column.
// Credentials: --user or $REHAB_USER; password from $REHAB_PASSWORD,
// --password-file or --password-stdin (never on the command line). The
// session token is cached in $REHAB_CONSOLE_TOKEN_FILE (default
// ~/.local/state/rehablink/console-token, mode 0600) or given as $REHAB_TOKEN.
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <thread>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "clinic/console/plan_file.hpp"
#include "clinic/console/transport.hpp"
#include "clinic/prescription/plan.hpp"
#include "clinic/review/review.hpp"
#include "clinic/review/units.hpp"
#include "clinic/stores/open.hpp"
#include "device/cli/options.hpp"
#include "device/core/log.hpp"
#include "device/core/version.hpp"

namespace {

using nlohmann::json;
using namespace rehab;
using console::Reply;

enum Exit { kOk = 0, kInternal = cli::kInternal, kUsage = cli::kUsage, kUnreachable = 3, kAuth = 4, kNotFound = 5, kValidation = 6,
            kConflict = 7, kBadInput = 8, kServer = 9 };

struct Globals {
  std::string server = "http://127.0.0.1:8470";
  std::string ca_file;
  std::string db;
  bool json_out = false;
  std::string user;
  std::string password_file;
  bool password_stdin = false;
};

Globals g;
std::unique_ptr<console::Transport> transport;
std::string token;

std::string token_file() {
  if (const char* f = std::getenv("REHAB_CONSOLE_TOKEN_FILE"); f && *f) return f;
  const char* home = std::getenv("HOME");
  return std::string(home ? home : ".") + "/.local/state/rehablink/console-token";
}

// The cache holds "server token" on one line.
std::string cached_token() {
  std::ifstream f(token_file());
  std::string server, tok;
  if (f >> server >> tok && server == g.server) return tok;
  return {};
}
void cache_token(const std::string& tok) {
  const std::filesystem::path p(token_file());
  std::error_code ec;
  std::filesystem::create_directories(p.parent_path(), ec);
  const mode_t old = umask(077);
  {
    std::ofstream f(p, std::ios::trunc);
    f << g.server << " " << tok << "\n";
  }
  umask(old);
  ::chmod(p.c_str(), 0600);
}

[[noreturn]] void fail(int code, const std::string& m) {
  log::error("%s", m.c_str());
  std::exit(code);
}

int exit_for(int status) {
  if (status == 0) return kUnreachable;
  if (status == 401 || status == 403 || status == 429) return kAuth;
  if (status == 404) return kNotFound;
  if (status == 422) return kValidation;
  if (status == 409) return kConflict;
  if (status == 400 || status == 405 || status == 413 || status == 415) return kBadInput;
  if (status >= 500) return kServer;
  return kInternal;
}

std::string read_password() {
  if (const char* p = std::getenv("REHAB_PASSWORD"); p && *p) return p;
  std::string pw;
  if (!g.password_file.empty()) {
    std::ifstream f(g.password_file);
    if (!f) fail(kBadInput, "cannot read password file " + g.password_file);
    std::getline(f, pw);
    return pw;
  }
  if (g.password_stdin || !isatty(STDIN_FILENO)) {
    std::getline(std::cin, pw);
    return pw;
  }
  std::fprintf(stderr, "password for %s: ", g.user.c_str());
  termios t{};
  tcgetattr(STDIN_FILENO, &t);
  termios quiet = t;
  quiet.c_lflag &= ~static_cast<tcflag_t>(ECHO);
  tcsetattr(STDIN_FILENO, TCSANOW, &quiet);
  std::getline(std::cin, pw);
  tcsetattr(STDIN_FILENO, TCSANOW, &t);
  std::fprintf(stderr, "\n");
  return pw;
}

bool login() {
  if (g.user.empty()) return false;
  const json body = {{"user", g.user}, {"password", read_password()}};
  Reply r = transport->call("POST", "/api/login", &body, "");
  if (r.status == 0) fail(kUnreachable, r.transport_error);
  if (r.status != 200) fail(exit_for(r.status), r.body["error"].value("message", "login failed"));
  token = r.body["token"].get<std::string>();
  cache_token(token);
  return true;
}

// Reports a failed call (every validation message) and exits with its code.
[[noreturn]] void fail_reply(const Reply& r) {
  const json& e = r.body.is_object() && r.body.contains("error") ? r.body["error"] : json::object();
  if (g.json_out) std::cout << r.body.dump(2) << "\n";
  std::string msg = e.value("message", std::string("request failed (HTTP ") + std::to_string(r.status) + ")");
  if (g.db.empty() && r.status == 401 && g.user.empty()) msg += " (log in: rehab-console login --user NAME)";
  log::error("%s", msg.c_str());
  if (e.contains("fields"))
    for (const auto& f : e["fields"]) {
      std::string allowed = f.value("allowed", "");
      std::fprintf(stderr, "  %s: %s%s\n", f.value("path", "").c_str(), f.value("message", "").c_str(),
                   allowed.empty() ? "" : (" (allowed: " + allowed + ")").c_str());
    }
  std::exit(exit_for(r.status));
}

// Calls the API; logs in when needed and possible; exits on failure
// (printing every validation message). The whole reply: an HTML report is
// its `text`.
Reply call_api(const std::string& method, const std::string& path, const json* body = nullptr) {
  if (!g.db.empty()) {
    Reply r = transport->call(method, path, body, "");
    if (r.status >= 200 && r.status < 300) return r;
    fail_reply(r);
  }
  if (token.empty()) {
    if (const char* t = std::getenv("REHAB_TOKEN"); t && *t) token = t;
  }
  if (token.empty()) token = cached_token();
  if (token.empty()) login();
  Reply r = transport->call(method, path, body, token);
  if (r.status == 401 && !g.user.empty()) {
    login();
    r = transport->call(method, path, body, token);
  }
  if (r.status == 0) fail(kUnreachable, r.transport_error);
  if (r.status >= 200 && r.status < 300) return r;
  fail_reply(r);
}
json api(const std::string& method, const std::string& path, const json* body = nullptr) {
  return call_api(method, path, body).body;
}

void print(const json& j, const std::function<void(const json&)>& human) {
  if (g.json_out) {
    std::cout << j.dump(2) << "\n";
  } else {
    human(j);
  }
}

std::string s(const json& j, const char* k) {
  if (!j.contains(k) || j[k].is_null()) return "-";
  if (j[k].is_string()) return j[k].get<std::string>().empty() ? "-" : j[k].get<std::string>();
  return j[k].dump();
}

void print_rx_line(const json& v) {
  std::printf("%-16s v%-3s %-8s %-12s %-10s %-12s %s%s\n", s(v, "id").c_str(), s(v, "version").c_str(),
              v.value("active", true) ? "active" : "revoked", s(v, "device_id").c_str(), s(v, "patient_id").c_str(),
              s(v, "delivery").c_str(), s(v, "issued_utc").c_str(),
              v.value("delivery_reason", "").empty() ? "" : ("  reason: " + v.value("delivery_reason", "")).c_str());
}

std::string url_escape(const std::string& in) {
  std::string out;
  for (unsigned char c : in) {
    if (std::isalnum(c) || c == '-' || c == '_' || c == '.') {
      out.push_back(static_cast<char>(c));
    } else {
      char buf[4];
      std::snprintf(buf, sizeof buf, "%%%02X", c);
      out += buf;
    }
  }
  return out;
}

// A device's calibration (GET/POST /api/devices/ID/calibration) for people:
// its state, the capture's progress, then the fitted offsets with their
// standard deviations and the post-fit residual in deg (mm for the ULRR lift).
std::string progress_line(const json& c) {
  const json& p = c["progress"];
  std::string line = "calibration " + s(c, "request_id") + " of " + s(c, "device_id") + ": " + s(c, "state");
  if (p.is_object() && c.value("running", false)) {
    char buf[160];
    std::snprintf(buf, sizeof buf, ", captured %.1f of %.1f s%s", p.value("seconds_captured", 0.0),
                  p.value("seconds_needed", 0.0), p.value("excitation_running", false) ? ", excitation running" : "");
    line += buf;
  }
  if (!c.value("reason", "").empty()) line += ": " + c.value("reason", "");
  return line;
}
void print_calibration(const json& c) {
  std::printf("%s\n", progress_line(c).c_str());
  const json& r = c["result"];
  if (!r.is_object()) return;
  std::printf("result version %s: %s%s\n", s(r, "version").c_str(), s(r, "status").c_str(),
              r.value("message", "").empty() ? "" : (" (" + r.value("message", "") + ")").c_str());
  if (r.value("status", "") != "succeeded") return;
  std::printf("  %-8s %12s %12s %14s %14s\n", "axis", "offset", "stddev", "rms before", "rms after");
  for (std::size_t k = 0; k < 3; ++k) {
    const json& ax = c["axes"][k];
    auto num = [&](const char* key) {
      const json& v = r[key][k];
      char buf[32];
      if (v.is_number()) std::snprintf(buf, sizeof buf, "%.4f", v.get<double>()); else std::snprintf(buf, sizeof buf, "-");
      return std::string(buf) + " " + ax.value("unit", "");
    };
    std::printf("  %-8s %12s %12s %14s %14s\n", ax.value("name", "").c_str(), num("offsets").c_str(),
                num("offsets_stddev").c_str(), num("rms_before").c_str(), num("rms_after").c_str());
  }
  std::printf("  %s samples, %s outliers\n", s(r, "samples").c_str(), s(r, "outliers").c_str());
  if (c.value("state", "") == "succeeded")
    std::printf("accept: rehab-console calibration accept --device-id %s --request %s (or reject)\n",
                s(c, "device_id").c_str(), s(c, "request_id").c_str());
}


// An instant as people read it: the API's local time with its offset (the
// patient's zone, else the clinic's), else the UTC field.
std::string shown_time(const json& j, const std::string& key) {
  if (j.contains(key + "_local") && j[key + "_local"].is_string()) return j[key + "_local"].get<std::string>();
  if (j.contains(key + "_utc") && j[key + "_utc"].is_string()) return j[key + "_utc"].get<std::string>();
  return "-";
}
// A length or angle of the metrics (SI in the API) in the reports' units:
// mm for the ULRR, degrees for SPINDLE.
std::string metric(const json& m, const char* key, std::size_t axis, int digits) {
  if (!m.is_object() || !m.contains(key) || !m[key].is_array() || m[key].size() <= axis || !m[key][axis].is_number())
    return "-";
  const auto u = review::units_for_name(m.value("unit", "m"));
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*f %s", digits, m[key][axis].get<double>() * u.scale, u.display);
  return buf;
}
void print_sessions(const json& j) {
  std::printf("%zu of %s recorded session(s) of %s; times in %s\n", j["sessions"].size(), s(j, "total").c_str(),
              s(j, "patient_id").c_str(), s(j, "time_zone").c_str());
  std::printf("%-29s %-12s %-28s %-9s %6s %5s %12s %12s %6s\n", "STARTED", "DEVICE", "SESSION", "STATUS", "BLOCKS",
              "REPS", "MD x", "ROM x", "LOST");
  for (const auto& x : j["sessions"]) {
    const json& m = x.contains("metrics") ? x["metrics"] : json::object();
    std::printf("%-29s %-12s %-28s %-9s %6s %5s %12s %12s %6s\n", shown_time(x, "started").c_str(),
                s(x, "device_id").c_str(), s(x, "session_id").c_str(), s(x, "status").c_str(),
                s(x, "blocks_completed").c_str(), m.is_object() ? s(m, "repetitions").c_str() : "-",
                metric(m, "tracking_md", 0, 2).c_str(), metric(m, "rom", 0, 1).c_str(), s(x, "samples_lost").c_str());
  }
}
// rehab-review's text of a session, with the times in the patient's zone.
void print_session(json j) {
  auto local = [](json& o, const char* utc, const char* loc) {
    if (o.is_object() && o.contains(loc) && o[loc].is_string()) o[utc] = o[loc];
  };
  local(j["session"], "started_utc", "started_local");
  local(j["session"], "ended_utc", "ended_local");
  for (auto& f : j["faults"]) local(f, "utc", "local");
  for (auto& gap : j["gaps"]) local(gap, "after_utc", "after_local");
  std::printf("%s", review::show_text(j).c_str());
  std::printf("times in %s\n", s(j, "time_zone").c_str());
}
void print_trend(const json& j) {
  std::printf("patient %s: %zu session(s); dates in %s\n", s(j, "patient_id").c_str(), j["sessions"].size(),
              s(j, "time_zone").c_str());
  std::printf("%-29s %-28s %-12s %12s %12s %12s %9s %5s\n", "STARTED", "SESSION", "DEVICE", "MD x", "RMSD x", "ROM x",
              "SPARC", "REPS");
  for (const auto& x : j["sessions"]) {
    const json& m = x["metrics"];
    char sparc[24] = "-";
    if (m.contains("sparc") && m["sparc"].is_number()) std::snprintf(sparc, sizeof sparc, "%.2f", m["sparc"].get<double>());
    std::printf("%-29s %-28s %-12s %12s %12s %12s %9s %5s\n", shown_time(x, "started").c_str(), s(x, "session_id").c_str(),
                s(x, "device_id").c_str(), metric(m, "tracking_md", 0, 2).c_str(), metric(m, "tracking_rmsd", 0, 2).c_str(),
                metric(m, "rom", 0, 1).c_str(), sparc, s(m, "repetitions").c_str());
  }
}
// An HTML report (GET .../report) into `file` ("-": standard output).
void write_report(const std::string& path, const std::string& file) {
  const Reply r = call_api("GET", path);
  if (file == "-") {
    std::cout << r.text;
    return;
  }
  std::ofstream f(file, std::ios::binary | std::ios::trunc);
  if (!(f << r.text) || !f.flush()) fail(kBadInput, "cannot write the report to " + file);
  std::printf("wrote %s (%zu bytes)\n", file.c_str(), r.text.size());
}
std::string with_dates(std::string q, const std::string& from, const std::string& to) {
  if (!from.empty()) q += (q.empty() ? "" : "&") + std::string("from=") + url_escape(from);
  if (!to.empty()) q += (q.empty() ? "" : "&") + std::string("to=") + url_escape(to);
  return q.empty() ? q : "?" + q;
}
}  // namespace

namespace {
int run(int argc, char** argv) {
  CLI::App app{"rehab-console: manage patients, therapists, devices and prescriptions of a RehabLink clinic."};
  app.set_version_flag("--version", rehab::version::line("rehab-console"));
  cli::Style style(app, "rehab-console", log::Style::kTool,
                   "  3   server unreachable\n"
                   "  4   not logged in, not allowed or locked out\n"
                   "  5   not found\n"
                   "  6   validation failed; calibrate --wait: the fit failed or was refused\n"
                   "  7   conflict: a stale version, an assignment; calibration accept --wait: the device\n"
                   "      refused the calibration (or did not apply it within 30 s)\n"
                   "  8   bad input: an unreadable or malformed request\n"
                   "  9   server error\n");
  app.require_subcommand(1);
  app.option_defaults()->always_capture_default();
  if (const char* u = std::getenv("REHAB_USER")) g.user = u;
  if (const char* sv = std::getenv("REHAB_SERVER")) g.server = sv;
  app.add_option("--server", g.server, "rehab-clinic URL ($REHAB_SERVER); https:// verifies its certificate");
  if (const char* ca = std::getenv("REHAB_CA_FILE")) g.ca_file = ca;
  app.add_option("--ca-file", g.ca_file,
                 "CA certificate(s), PEM, that an https:// --server's certificate must chain to (the clinic's web "
                 "CA, rehab-pki web); default: the system's CA store ($REHAB_CA_FILE)");
  style.db(app, g.db,
                 "work on this clinic database directly instead of a server (acts as admin): a SQLite file "
                 "(the clinic host's: /var/lib/rehablink/clinic/clinic.db, run as user rehablink) "
                 "or postgresql://user@host/db[?site=ID]");
  style.json(app, g.json_out, "print the API's JSON");
  app.add_option("--user", g.user, "therapist login ($REHAB_USER)");
  app.add_option("--password-file", g.password_file, "read the password from this file's first line");
  app.add_flag("--password-stdin", g.password_stdin, "read the password from standard input");

  // ---- session
  auto* c_login = app.add_subcommand("login", "log in and cache the session token");
  auto* c_logout = app.add_subcommand("logout", "end the session");
  auto* c_whoami = app.add_subcommand("whoami", "show the logged-in therapist");

  // ---- patients
  auto* c_pat = app.add_subcommand("patients", "patients (pseudonymous)")->require_subcommand(1);
  std::string p_id, p_alias, p_therapist, p_name, p_birth, p_record, p_contact;
  bool p_identity = false;
  int days = 7;
  auto* p_add = c_pat->add_subcommand("add", "add a patient (a pseudonymous id is generated unless --id)");
  p_add->add_option("--id", p_id, "patient id");
  p_add->add_option("--alias", p_alias, "non-identifying label");
  p_add->add_option("--therapist", p_therapist, "responsible therapist id");
  p_add->add_option("--full-name", p_name, "identifying detail, stored apart");
  p_add->add_option("--birth-date", p_birth, "identifying detail (YYYY-MM-DD), stored apart");
  p_add->add_option("--record-number", p_record, "identifying detail, stored apart");
  p_add->add_option("--contact", p_contact, "identifying detail, stored apart");
  std::optional<std::string> p_zone, p_language, p_new_alias;
  p_add->add_option("--time-zone", p_zone, "IANA time zone the patient's days are counted in (default: the clinic's)");
  p_add->add_option("--language", p_language, "BCP 47 tag of the patient's page at home: en, es, de, it, zh-Hans, ar");
  auto* p_update = c_pat->add_subcommand("update", "change a patient's alias, time zone or language (audited)");
  p_update->add_option("id", p_id, "patient id")->required();
  p_update->add_option("--alias", p_new_alias, "non-identifying label");
  p_update->add_option("--time-zone", p_zone, "IANA time zone ('' : the clinic's)");
  p_update->add_option("--language", p_language, "BCP 47 language tag ('' : the display's own)");
  auto* p_list = c_pat->add_subcommand("list", "list patients");
  auto* p_show = c_pat->add_subcommand("show", "show a patient, its prescriptions and devices");
  p_show->add_option("id", p_id, "patient id")->required();
  p_show->add_flag("--identity", p_identity, "also show identifying details (audited)");
  auto* p_adh = c_pat->add_subcommand("adherence", "sessions done against sessions prescribed");
  p_adh->add_option("id", p_id, "patient id")->required();
  p_adh->add_option("--days", days, "window in days")->check(CLI::Range(1, 366));
  std::string from_date, to_date, report_file;
  auto* p_trend = c_pat->add_subcommand("trend", "a patient's metrics across sessions (dates in the patient's zone)");
  p_trend->add_option("id", p_id, "patient id")->required();
  p_trend->add_option("--from", from_date, "first day: YYYY-MM-DD (the patient's local day) or an instant ...Z");
  p_trend->add_option("--to", to_date, "last day (included), as --from");
  p_trend->add_option("--report", report_file, "write the HTML trend report to this file ('-': standard output)");

  // ---- sessions (the site database the recorder writes)
  auto* c_ses = app.add_subcommand("sessions", "recorded sessions and their results")->require_subcommand(1);
  std::string ses_device, ses_id;
  int ses_limit = 50;
  auto* ses_list = c_ses->add_subcommand("list", "a patient's sessions with their headline metrics, newest first");
  ses_list->add_option("--patient", p_id, "patient id")->required();
  ses_list->add_option("--device", ses_device, "only this device's");
  ses_list->add_option("--from", from_date, "from this day: YYYY-MM-DD (the patient's local day) or an instant ...Z");
  ses_list->add_option("--to", to_date, "to this day (included), as --from");
  ses_list->add_option("--limit", ses_limit, "at most this many")->check(CLI::Range(1, 500));
  auto* ses_show = c_ses->add_subcommand("show", "one session: blocks, metrics, faults and gaps");
  auto* ses_report = c_ses->add_subcommand("report", "write one session's HTML report (prints on A4)");
  for (CLI::App* sc : {ses_show, ses_report}) {
    sc->add_option("device", ses_device, "device id")->required();
    sc->add_option("session", ses_id, "session id")->required();
  }
  ses_report->add_option("--output,-o", report_file, "file to write ('-': standard output; default session-DEVICE-SESSION.html)");

  // ---- therapists
  auto* c_ther = app.add_subcommand("therapists", "therapist accounts")->require_subcommand(1);
  std::string t_id, t_name, t_newpw_file;
  bool t_admin = false;
  auto* t_add = c_ther->add_subcommand("add", "add a therapist (admin only); password from $REHAB_NEW_PASSWORD or --new-password-file");
  t_add->add_option("--id", t_id, "login name")->required();
  t_add->add_option("--name", t_name, "display name");
  t_add->add_flag("--admin", t_admin, "may manage therapists");
  t_add->add_option("--new-password-file", t_newpw_file, "file whose first line is the new password");
  auto* t_list = c_ther->add_subcommand("list", "list therapists");
  auto* t_show = c_ther->add_subcommand("show", "show a therapist");
  t_show->add_option("id", t_id, "login name")->required();

  // ---- devices
  auto* c_dev = app.add_subcommand("devices", "devices (filled from their DeviceInfo, or registered here)")->require_subcommand(1);
  std::string d_id, d_model, d_serial, d_patient;
  auto* d_add = c_dev->add_subcommand("add", "register a device");
  style.device_id(*d_add, d_id, "device id (<= 32 characters)", true, {"--id"});
  d_add->add_option("--model", d_model, "spindle or ulrr")->required()->check(CLI::IsMember({"spindle", "ulrr"}));
  d_add->add_option("--serial", d_serial, "serial number");
  auto* d_list = c_dev->add_subcommand("list", "list devices with their live status");
  auto* d_show = c_dev->add_subcommand("show", "show a device");
  d_show->add_option("id", d_id, "device id")->required();

  // ---- prescriptions
  std::string rx_patient, rx_device, rx_file, rx_format, rx_id, reason;
  std::optional<unsigned> base_version, version;
  bool dry_run = false;
  auto add_prescribe_opts = [&](CLI::App* c) {
    c->add_option("--patient", rx_patient, "patient id")->required();
    style.device_id(*c, rx_device, "device id", true, {"--device"});
    c->add_option("--file", rx_file, "plan file (.toml or .json)")->required()->check(CLI::ExistingFile);
    c->add_option("--format", rx_format, "toml or json (default: from the file name)")->check(CLI::IsMember({"toml", "json"}));
    c->add_option("--prescription", rx_id, "the prescription to give a new version (default: the one in force)");
    c->add_option("--base-version", base_version, "the version your plan is based on (refused if it moved on)");
  };
  auto* c_prescribe = app.add_subcommand("prescribe", "validate a plan file and issue it to a device");
  add_prescribe_opts(c_prescribe);
  c_prescribe->add_flag("--dry-run", dry_run, "validate only, store nothing");
  auto* c_validate = app.add_subcommand("validate", "validate a plan file against a patient and device (stores nothing)");
  add_prescribe_opts(c_validate);
  auto* c_assign = app.add_subcommand("assign", "assign a device to a patient (--patient '' unassigns)");
  style.device_id(*c_assign, d_id, "device id", true, {"--device"});
  c_assign->add_option("--patient", d_patient, "patient id")->required();
  auto* c_revoke = app.add_subcommand("revoke", "revoke a prescription (the device must stop using it)");
  c_revoke->add_option("id", rx_id, "prescription id")->required();
  c_revoke->add_option("--reason", reason, "why")->required();
  c_revoke->add_option("--base-version", base_version, "the version you are revoking");
  auto* c_history = app.add_subcommand("history", "every version of a prescription with its delivery state");
  c_history->add_option("id", rx_id, "prescription id")->required();
  auto* c_adh = app.add_subcommand("adherence", "sessions done against sessions prescribed");
  c_adh->add_option("--patient", p_id, "patient id")->required();
  c_adh->add_option("--days", days, "window in days")->check(CLI::Range(1, 366));
  auto* c_rx = app.add_subcommand("prescriptions", "list and show prescriptions")->require_subcommand(1);
  auto* rx_list = c_rx->add_subcommand("list", "latest version of each prescription");
  rx_list->add_option("--patient", rx_patient, "only this patient's");
  style.device_id(*rx_list, rx_device, "only this device's", false, {"--device"});
  auto* rx_show = c_rx->add_subcommand("show", "a prescription's plan (human units)");
  rx_show->add_option("id", rx_id, "prescription id")->required();
  rx_show->add_option("--version", version, "version (default: latest)");
  // ---- calibration
  std::string cal_device, cal_request, cal_reason;
  double cal_duration = 20.0;
  bool cal_no_excitation = false, cal_time_offset = false, cal_wait = false;
  int cal_timeout = 0;
  auto* c_calibrate = app.add_subcommand(
      "calibrate", "start a calibration of a device (rehab-calibrate serve captures it, the device must be idle)");
  style.device_id(*c_calibrate, cal_device, "device id", true, {"--device"});
  c_calibrate->add_option("--duration", cal_duration, "capture duration in s")->check(CLI::Range(1.0, 600.0));
  c_calibrate->add_flag("--no-excitation", cal_no_excitation, "do not drive the device (someone moves it by hand)");
  c_calibrate->add_flag("--fit-time-offset", cal_time_offset, "also fit the motion capture's time offset");
  c_calibrate->add_flag("--wait", cal_wait, "show the progress until the result (exit 6 when the fit failed or was refused)");
  c_calibrate->add_option("--timeout", cal_timeout, "with --wait: give up after this many s (0: the duration + 120 s)")
      ->check(CLI::NonNegativeNumber);
  auto* c_cal = app.add_subcommand("calibration", "a device's latest calibration: show, accept, reject")->require_subcommand(1);
  auto* cal_show = c_cal->add_subcommand("show", "its state, progress and result");
  style.device_id(*cal_show, cal_device, "device id", true, {"--device"});
  style.json(*cal_show, g.json_out, "print the API's JSON");
  auto* cal_accept = c_cal->add_subcommand("accept", "tell the device to apply the result (it may refuse, saying why)");
  auto* cal_reject = c_cal->add_subcommand("reject", "reject the result (the device keeps its calibration)");
  for (CLI::App* sc : {cal_accept, cal_reject}) {
    style.device_id(*sc, cal_device, "device id", true, {"--device"});
    sc->add_option("--request", cal_request, "the calibration's request id (rehab-console calibration show)")->required();
  }
  cal_reject->add_option("--reason", cal_reason, "why");
  cal_accept->add_flag("--wait", cal_wait, "wait until the device applied or refused it (exit 7 when refused)");

  auto* c_audit = app.add_subcommand("audit", "who changed what and when");
  std::string a_type, a_id;
  int a_limit = 50;
  c_audit->add_option("--entity-type", a_type, "patient, therapist, device, prescription");
  c_audit->add_option("--entity-id", a_id, "id");
  c_audit->add_option("--limit", a_limit, "entries")->check(CLI::Range(1, 10000));

  // Global options are accepted after the command too (rehab-console login --user x).
  std::function<void(CLI::App*)> fall = [&](CLI::App* a) {
    for (CLI::App* sub : a->get_subcommands([](CLI::App*) { return true; })) {
      sub->fallthrough();
      fall(sub);
    }
  };
  fall(&app);
  if (auto rc = style.parse(argc, argv)) return *rc;

  if (!g.db.empty()) {
    auto store = stores::open_clinic_store(g.db);  // a SQLite file or a postgresql:// URI
    if (!store) fail(kBadInput, store.error().message);
    clinic::Principal local;
    const char* who = std::getenv("USER");
    local.local_user = who && *who ? who : "console";
    transport = console::local_transport(std::move(*store), local);
  } else {
    if (g.server.rfind("http://", 0) != 0 && g.server.rfind("https://", 0) != 0)
      fail(kUsage, "--server must be an http:// or https:// URL, got " + g.server);
    auto t = console::http_transport(g.server, g.ca_file);
    if (!t) fail(kUsage, t.error().message);
    transport = std::move(*t);
  }

  if (*c_login) {
    if (!g.db.empty()) fail(kUsage, "a local --db console needs no login");
    if (g.user.empty()) fail(kUsage, "login needs --user or $REHAB_USER");
    login();
    std::printf("logged in as %s at %s\n", g.user.c_str(), g.server.c_str());
    return kOk;
  }
  if (*c_logout) {
    token = cached_token();
    if (token.empty()) {
      std::printf("not logged in\n");
      return kOk;
    }
    Reply r = transport->call("POST", "/api/logout", nullptr, token);
    std::error_code ec;
    std::filesystem::remove(token_file(), ec);
    if (r.status == 0) fail(kUnreachable, r.transport_error);
    std::printf("logged out\n");
    return kOk;
  }
  if (*c_whoami) {
    print(api("GET", "/api/me"), [](const json& j) { std::printf("%s (%s)\n", s(j, "id").c_str(), s(j, "role").c_str()); });
    return kOk;
  }

  if (*p_add) {
    json b = {{"alias", p_alias}};
    if (!p_id.empty()) b["id"] = p_id;
    if (!p_therapist.empty()) b["therapist_id"] = p_therapist;
    if (p_zone) b["time_zone"] = *p_zone;
    if (p_language) b["language"] = *p_language;
    if (!p_name.empty() || !p_birth.empty() || !p_record.empty() || !p_contact.empty())
      b["identity"] = {{"full_name", p_name}, {"birth_date", p_birth}, {"record_number", p_record}, {"contact", p_contact}};
    print(api("POST", "/api/patients", &b), [](const json& j) { std::printf("%s\n", s(j, "id").c_str()); });
    return kOk;
  }
  if (*p_list) {
    print(api("GET", "/api/patients"), [](const json& j) {
      for (const auto& p : j["patients"])
        std::printf("%-16s %-12s %s\n", s(p, "id").c_str(), s(p, "therapist_id").c_str(), s(p, "alias").c_str());
    });
    return kOk;
  }
  if (*p_show) {
    json j = api("GET", "/api/patients/" + url_escape(p_id));
    if (p_identity) j["identity"] = api("GET", "/api/patients/" + url_escape(p_id) + "/identity")["identity"];
    print(j, [](const json& p) {
      std::printf("patient %s  alias: %s  therapist: %s  revision %s\n", s(p, "id").c_str(), s(p, "alias").c_str(),
                  s(p, "therapist_id").c_str(), s(p, "revision").c_str());
      if (p.contains("identity") && p["identity"].is_object())
        std::printf("identity: %s, born %s, record %s\n", s(p["identity"], "full_name").c_str(),
                    s(p["identity"], "birth_date").c_str(), s(p["identity"], "record_number").c_str());
      std::printf("time zone: %s%s, language: %s\n", s(p, "time_zone_in_effect").c_str(),
                  p.value("time_zone", "").empty() ? " (the clinic's)" : "",
                  p.value("language", "").empty() ? "the display's own" : s(p, "language").c_str());
      std::printf("devices: %s\nprescriptions:\n", p["devices"].dump().c_str());
      for (const auto& v : p["prescriptions"]) print_rx_line(v);
    });
    return kOk;
  }
  if (*p_update) {
    const json cur = api("GET", "/api/patients/" + url_escape(p_id));
    json b = {{"revision", cur["revision"]}};
    if (p_new_alias) b["alias"] = *p_new_alias;
    if (p_zone) b["time_zone"] = *p_zone;
    if (p_language) b["language"] = *p_language;
    if (b.size() == 1) fail(kUsage, "patients update: give --alias, --time-zone or --language");
    print(api("PATCH", "/api/patients/" + url_escape(p_id), &b), [](const json& p) {
      std::printf("patient %s revision %s: alias %s, time zone %s, language %s\n", s(p, "id").c_str(),
                  s(p, "revision").c_str(), s(p, "alias").c_str(),
                  p.value("time_zone", "").empty() ? "the clinic's" : s(p, "time_zone").c_str(),
                  p.value("language", "").empty() ? "the display's own" : s(p, "language").c_str());
    });
    return kOk;
  }
  if (*p_trend) {
    const std::string path = "/api/patients/" + url_escape(p_id) + "/trend";
    if (!report_file.empty()) {
      write_report(path + "/report" + with_dates("", from_date, to_date), report_file);
      return kOk;
    }
    print(api("GET", path + with_dates("", from_date, to_date)), print_trend);
    return kOk;
  }
  if (*ses_list) {
    std::string q = "patient=" + url_escape(p_id) + "&limit=" + std::to_string(ses_limit);
    if (!ses_device.empty()) q += "&device=" + url_escape(ses_device);
    print(api("GET", "/api/sessions" + with_dates(q, from_date, to_date)), print_sessions);
    return kOk;
  }
  if (*ses_show) {
    print(api("GET", "/api/sessions/" + url_escape(ses_device) + "/" + url_escape(ses_id)), print_session);
    return kOk;
  }
  if (*ses_report) {
    write_report("/api/sessions/" + url_escape(ses_device) + "/" + url_escape(ses_id) + "/report",
                 report_file.empty() ? "session-" + ses_device + "-" + ses_id + ".html" : report_file);
    return kOk;
  }
  if (*p_adh || *c_adh) {
    print(api("GET", "/api/patients/" + url_escape(p_id) + "/adherence?days=" + std::to_string(days)), [](const json& a) {
      // Whole sessions, as a therapist counts them (the exact figure stays in --json).
      std::printf("patient %s, %s .. %s: %s of %s expected sessions completed, %s partial\n",
                  s(a, "patient_id").c_str(), s(a, "from_date").c_str(), s(a, "to_date").c_str(),
                  s(a, "completed_sessions").c_str(), s(a, "expected_whole_sessions").c_str(),
                  s(a, "partial_sessions").c_str());
      if (a.contains("week")) {
        const json& w = a["week"];
        std::printf("this week (from Monday %s): %s of %s sessions due so far completed, %s prescribed this week\n",
                    s(w, "start_date").c_str(), s(w, "completed_sessions").c_str(),
                    s(w, "expected_whole_sessions").c_str(), s(w, "week_whole_sessions").c_str());
      }
      for (const auto& d : a["per_day"])
        std::printf("  %s  completed %s  partial %s%s\n", s(d, "date").c_str(), s(d, "completed").c_str(),
                    s(d, "partial").c_str(), d.value("over_daily_limit", false) ? "  (above sessions_per_day)" : "");
    });
    return kOk;
  }

  if (*t_add) {
    std::string pw;
    if (!t_newpw_file.empty()) {
      std::ifstream f(t_newpw_file);
      if (!f) fail(kBadInput, "cannot read " + t_newpw_file);
      std::getline(f, pw);
    } else if (const char* e = std::getenv("REHAB_NEW_PASSWORD")) {
      pw = e;
    } else {
      fail(kUsage, "the new therapist's password comes from $REHAB_NEW_PASSWORD or --new-password-file");
    }
    json b = {{"id", t_id}, {"name", t_name.empty() ? t_id : t_name}, {"role", t_admin ? "admin" : "therapist"},
              {"password", pw}};
    print(api("POST", "/api/therapists", &b), [](const json& j) { std::printf("%s\n", s(j, "id").c_str()); });
    return kOk;
  }
  if (*t_list) {
    print(api("GET", "/api/therapists"), [](const json& j) {
      for (const auto& t : j["therapists"])
        std::printf("%-16s %-10s %-8s %s\n", s(t, "id").c_str(), s(t, "role").c_str(),
                    t.value("active", false) ? "active" : "disabled", s(t, "name").c_str());
    });
    return kOk;
  }
  if (*t_show) {
    print(api("GET", "/api/therapists/" + url_escape(t_id)), [](const json& t) {
      std::printf("%s (%s) %s, revision %s\n", s(t, "id").c_str(), s(t, "role").c_str(), s(t, "name").c_str(),
                  s(t, "revision").c_str());
    });
    return kOk;
  }

  if (*d_add) {
    json b = {{"id", d_id}, {"model", d_model}, {"serial", d_serial}};
    print(api("POST", "/api/devices", &b), [](const json& j) { std::printf("%s\n", s(j, "id").c_str()); });
    return kOk;
  }
  auto device_line = [](const json& d) {
    const json& rxj = d["prescription"];
    // A session that does not reach the site database is said on the line.
    const std::string rec = d["recording"].is_object() ? s(d["recording"], "state") : "";
    std::printf("%-12s %-8s %-8s patient %-12s %s  %s%s\n", s(d, "id").c_str(), s(d, "model").c_str(),
                d.value("online", false) ? "online" : "offline", s(d, "assigned_patient_id").c_str(),
                rxj.is_object() ? (s(rxj, "id") + " v" + s(rxj, "version") + " " + s(rxj, "delivery")).c_str() : "no prescription",
                d["live"].is_object() ? ("mode " + s(d["live"], "mode") + ", safety " + s(d["live"], "safety")).c_str() : "",
                rec == "recorded" ? ", recorded" : rec == "not_recorded" ? ", NOT RECORDED" : "");
  };
  if (*d_list) {
    print(api("GET", "/api/devices"), [&](const json& j) {
      for (const auto& d : j["devices"]) device_line(d);
    });
    return kOk;
  }
  if (*d_show) {
    print(api("GET", "/api/devices/" + url_escape(d_id)), [&](const json& d) {
      device_line(d);
      std::printf("serial %s, calibration version %s, last seen %s\n", s(d, "serial").c_str(),
                  s(d, "calibration_version").c_str(), s(d, "last_seen_utc").c_str());
    });
    return kOk;
  }
  if (*c_assign) {
    json b = {{"patient_id", d_patient}};
    print(api("POST", "/api/devices/" + url_escape(d_id) + "/assign", &b), [](const json& d) {
      std::printf("%s assigned to %s\n", s(d, "id").c_str(), s(d, "assigned_patient_id").c_str());
    });
    return kOk;
  }

  if (*c_prescribe || *c_validate) {
    auto fmt = rx_format.empty() ? prescription::plan_format_from_path(rx_file) : prescription::parse_plan_format(rx_format);
    if (!fmt) fail(kUsage, "cannot tell the format of " + rx_file + " from its name: use --format toml|json");
    // Checked here first: a file the clinic would refuse (too large, not
    // UTF-8, too deep, 1e400, a syntax error) is named with its line here.
    auto plan = console::read_plan_file(rx_file, *fmt);
    if (!plan)
      fail(plan.error().kind == console::PlanFileError::Kind::kMalformed ? kValidation : kBadInput, plan.error().message);
    json b = {{"patient_id", rx_patient}, {"device_id", rx_device}, {"plan_text", std::move(plan->text)},
              {"plan_format", std::string(prescription::to_string(*fmt))}};
    if (!rx_id.empty()) b["prescription_id"] = rx_id;
    if (base_version) b["base_version"] = *base_version;
    if (*c_validate || dry_run) {
      print(api("POST", "/api/prescriptions/validate", &b), [&](const json& j) {
        std::printf("%s is valid for device %s (limits: %s)\n", rx_file.c_str(), rx_device.c_str(),
                    s(j, "limits_source").c_str());
      });
      return kOk;
    }
    print(api("POST", "/api/prescriptions", &b), [](const json& j) {
      const json& v = j["prescription"];
      std::printf("issued %s version %s to device %s for patient %s (delivery: %s)\n", s(v, "id").c_str(),
                  s(v, "version").c_str(), s(v, "device_id").c_str(), s(v, "patient_id").c_str(),
                  s(v, "delivery").c_str());
    });
    return kOk;
  }
  if (*c_revoke) {
    json b = {{"reason", reason}};
    if (base_version) b["base_version"] = *base_version;
    print(api("POST", "/api/prescriptions/" + url_escape(rx_id) + "/revoke", &b), [](const json& j) {
      std::printf("revoked %s (version %s)\n", s(j["prescription"], "id").c_str(), s(j["prescription"], "version").c_str());
    });
    return kOk;
  }
  if (*c_history) {
    print(api("GET", "/api/prescriptions/" + url_escape(rx_id) + "/versions"), [](const json& j) {
      std::printf("%-16s %-4s %-8s %-12s %-10s %-12s %s\n", "prescription", "ver", "status", "device", "patient",
                  "delivery", "issued");
      for (const auto& v : j["versions"]) print_rx_line(v);
    });
    return kOk;
  }
  if (*rx_list) {
    std::string q;
    if (!rx_patient.empty()) q += "patient_id=" + url_escape(rx_patient);
    if (!rx_device.empty()) q += (q.empty() ? "" : "&") + std::string("device_id=") + url_escape(rx_device);
    print(api("GET", "/api/prescriptions" + (q.empty() ? "" : "?" + q)), [](const json& j) {
      for (const auto& v : j["prescriptions"]) print_rx_line(v);
    });
    return kOk;
  }
  if (*rx_show) {
    const std::string path = "/api/prescriptions/" + url_escape(rx_id) +
                             (version ? "/versions/" + std::to_string(*version) : std::string());
    print(api("GET", path), [](const json& v) {
      print_rx_line(v);
      std::printf("%s\n", v["plan"].dump(2).c_str());
    });
    return kOk;
  }
  if (*c_calibrate) {
    json b = {{"capture_duration_s", cal_duration}, {"run_excitation", !cal_no_excitation},
              {"fit_time_offset", cal_time_offset}};
    const std::string path = "/api/devices/" + url_escape(cal_device) + "/calibration";
    json c = api("POST", path, &b);
    if (!cal_wait) {
      print(c, [](const json& j) {
        std::printf("%s\nfollow it: rehab-console calibration show --device-id %s\n", progress_line(j).c_str(),
                    s(j, "device_id").c_str());
      });
      return kOk;
    }
    // Polled: the clinic keeps the latest progress the service publishes.
    const auto limit = std::chrono::steady_clock::now() +
                       std::chrono::seconds(cal_timeout > 0 ? cal_timeout : static_cast<int>(cal_duration) + 120);
    std::string last;
    // Each new progress line while it runs; the last state once, with the result.
    while (c.value("running", false)) {
      if (!g.json_out) {
        const std::string line = progress_line(c);
        if (line != last) std::printf("%s\n", line.c_str());
        std::fflush(stdout);
        last = line;
      }
      if (std::chrono::steady_clock::now() > limit) fail(kServer, "no calibration result within the timeout");
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
      c = api("GET", path);
    }
    if (g.json_out) std::cout << c.dump(2) << "\n";
    else print_calibration(c);
    return c.value("state", "") == "succeeded" ? kOk : kValidation;
  }
  if (*cal_show) {
    print(api("GET", "/api/devices/" + url_escape(cal_device) + "/calibration"), print_calibration);
    return kOk;
  }
  if (*cal_accept || *cal_reject) {
    const std::string base = "/api/devices/" + url_escape(cal_device) + "/calibration";
    json b = json::object();
    if (*cal_reject && !cal_reason.empty()) b["reason"] = cal_reason;
    json c = api("POST", base + "/" + url_escape(cal_request) + (*cal_accept ? "/accept" : "/reject"), &b);
    if (*cal_accept && cal_wait) {
      const auto limit = std::chrono::steady_clock::now() + std::chrono::seconds(30);
      while (c.value("state", "") == "accepted" && std::chrono::steady_clock::now() < limit) {
        std::this_thread::sleep_for(std::chrono::milliseconds(250));
        c = api("GET", base);
      }
    }
    print(c, [](const json& j) { std::printf("%s\n", progress_line(j).c_str()); });
    if (*cal_accept && cal_wait) return c.value("state", "") == "applied" ? kOk : kConflict;
    return kOk;
  }
  if (*c_audit) {
    std::string q = "limit=" + std::to_string(a_limit);
    if (!a_type.empty()) q += "&entity_type=" + url_escape(a_type);
    if (!a_id.empty()) q += "&entity_id=" + url_escape(a_id);
    print(api("GET", "/api/audit?" + q), [](const json& j) {
      for (const auto& e : j["entries"])
        std::printf("%s  %-22s %-24s %s %s  %s\n", s(e, "t_utc").c_str(), s(e, "actor").c_str(), s(e, "action").c_str(),
                    s(e, "entity_type").c_str(), s(e, "entity_id").c_str(), e["detail"].dump().c_str());
    });
    return kOk;
  }
  return kUsage;
}
}  // namespace

// Nothing may end the console with an uncaught exception (an abort and a
// core dump): one line and the internal-error exit code instead.
int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    log::error("internal error: %s", e.what());
  } catch (...) {
    log::error("internal error (unknown exception)");
  }
  return kInternal;
}
