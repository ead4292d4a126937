#include "device/cli/options.hpp"

#include <charconv>
#include <cstdlib>
#include <string_view>
#include <utility>

#include "idl/contract/ids.hpp"

namespace rehab::cli {

std::string exit_footer(const std::string& own, bool dds) {
  std::string f =
      "\nExit codes:\n"
      "  0   ok\n";
  f += own;
  f +=
      "  64  usage: a bad option, option value or configuration\n"
      "  70  internal error\n";
  if (dds) f += "  75  temporary failure (DDS transport fault, stall): restart\n";
  f += "Deprecated option spellings still work and print a warning.";
  return f;
}

Style::Style(CLI::App& app, std::string tool, log::Style log_style, const std::string& own_exit_codes)
    : app_(app), tool_(std::move(tool)), own_exit_codes_(own_exit_codes) {
  log::init(tool_, log_style);
  app_.footer(exit_footer(own_exit_codes_));
  app_.add_option(kLogLevel, log_level_, "error, warning, notice, info or debug: the least severe message shown")
      ->check(CLI::IsMember({"error", "warning", "notice", "info", "debug"}))
      ->capture_default_str();
}

void Style::warn_deprecated(const std::string& old_name, const std::string& new_name) const {
  log::warning("%s is deprecated; use %s", old_name.c_str(), new_name.c_str());
}

template <class T>
CLI::Option* Style::add(CLI::App& on, const char* name, T& value, const std::string& help, bool required,
                        const std::vector<std::string>& deprecated,
                        const std::function<void(CLI::Option*)>& configure) {
  // Not CLI11's required(): an old spelling must satisfy it too (parse() checks).
  CLI::Option* o = on.add_option(name, value, required ? help + " (required)" : help);
  if (configure) configure(o);
  Required r{&on, o, {}};
  for (const auto& old : deprecated) {
    CLI::Option* a = on.add_option(old, value, "deprecated: use " + std::string(name))->group("");
    if (configure) configure(a);
    a->each([this, old, n = std::string(name)](const std::string&) { warn_deprecated(old, n); });
    r.aliases.push_back(a);
  }
  if (required) required_.push_back(std::move(r));
  return o;
}

namespace {
// The deployment's environment (deploy/systemd/*.env) gives the defaults of
// the DDS options; the command line overrides them.
const char* env_value(const char* name) {
  const char* v = std::getenv(name);
  return v != nullptr && *v != '\0' ? v : nullptr;
}
}  // namespace

CLI::Option* Style::dds_domain(CLI::App& on, int& domain, std::vector<std::string> deprecated) {
  // A tool on the DDS bus can meet the transport fault (device/dds/fastdds_log.hpp).
  if (app_.get_footer().find("  75  ") == std::string::npos) app_.footer(exit_footer(own_exit_codes_, true));
  if (const char* e = env_value(kDomainEnv)) {
    const std::string_view v(e);
    int d = -1;
    const auto [end, ec] = std::from_chars(v.data(), v.data() + v.size(), d);
    if (ec != std::errc() || end != v.data() + v.size() || d < 0 || d > 232)
      env_errors_.push_back(std::string(kDomainEnv) + "=" + std::string(v) + ": a DDS domain id is a whole number in 0..232");
    else
      domain = d;
  }
  return add(on, kDdsDomain, domain, std::string("DDS domain id (default: $") + kDomainEnv + " when set)", false,
             deprecated, [](CLI::Option* o) { o->check(CLI::Range(0, 232))->capture_default_str(); });
}

CLI::Option* Style::dds_profile(CLI::App& on, std::string& profile, std::vector<std::string> deprecated) {
  if (const char* e = env_value(kProfileEnv)) profile = e;
  return add(on, kDdsProfile, profile,
             std::string("DDS participant profile of the XML profiles file (default: $") + kProfileEnv + " when set)",
             false, deprecated, [](CLI::Option* o) { o->capture_default_str(); });
}

namespace {
std::string check_device_id(const std::string& s) {
  return contract::id_length_ok(s, contract::kDeviceIdMaxLength)
             ? std::string()
             : "a device id has 1.." + std::to_string(contract::kDeviceIdMaxLength) + " characters";
}
}  // namespace

CLI::Option* Style::device_id(CLI::App& on, std::string& id, const std::string& help, bool required,
                              std::vector<std::string> deprecated) {
  return add(on, kDeviceId, id, help, required, deprecated, [](CLI::Option* o) { o->check(check_device_id); });
}

CLI::Option* Style::device_id(CLI::App& on, std::optional<std::string>& id, const std::string& help,
                              std::vector<std::string> deprecated) {
  return add(on, kDeviceId, id, help, false, deprecated, [](CLI::Option* o) { o->check(check_device_id); });
}

CLI::Option* Style::model(CLI::App& on, std::string& model, bool required, std::vector<std::string> deprecated) {
  return add(on, kModel, model, "robot model: spindle or ulrr", required, deprecated,
             [](CLI::Option* o) { o->check(CLI::IsMember({"spindle", "ulrr"})); });
}

CLI::Option* Style::listen(CLI::App& on, std::string& address, const std::string& help,
                           std::vector<std::string> deprecated) {
  return add(on, kListen, address, help, false, deprecated, [](CLI::Option* o) { o->capture_default_str(); });
}

CLI::Option* Style::db(CLI::App& on, std::string& db, const std::string& help, std::vector<std::string> deprecated) {
  return add(on, kDb, db, help, false, deprecated, {});
}

CLI::Option* Style::json(CLI::App& on, bool& json, const std::string& help) { return on.add_flag(kJson, json, help); }

std::optional<int> Style::parse(int argc, const char* const* argv) {
  // The threshold first: the deprecation warnings are written while parsing.
  for (int i = 1; i < argc; ++i) {
    const std::string_view arg = argv[i];
    std::optional<log::Level> level;
    if (arg == kLogLevel && i + 1 < argc) level = log::parse_level(argv[i + 1]);
    if (arg.rfind(std::string(kLogLevel) + "=", 0) == 0) level = log::parse_level(arg.substr(std::string_view(kLogLevel).size() + 1));
    if (level) log::set_threshold(*level);
  }
  try {
    app_.parse(argc, argv);
    after_parse();
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app_.exit(e);  // --help, --version
    std::string m = e.what();
    for (auto& ch : m)
      if (ch == '\n') ch = ' ';
    log::error("%s (see --help)", m.c_str());
    return kUsage;
  }
  return std::nullopt;
}

void Style::after_parse() {
  if (!env_errors_.empty()) throw CLI::ValidationError(env_errors_.front());
  for (const auto& r : required_) {
    if (r.app != &app_ && !r.app->parsed()) continue;
    bool given = r.option->count() > 0;
    for (const auto* a : r.aliases) given = given || a->count() > 0;
    if (!given) throw CLI::RequiredError(r.option->get_name());
  }
  if (auto level = log::parse_level(log_level_)) log::set_threshold(*level);
}

int Style::usage_error(const std::string& message) const {
  log::error("%s", message.c_str());
  return kUsage;
}

}  // namespace rehab::cli
