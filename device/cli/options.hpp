#pragma once
// One command-line style for every rehab-* program: the shared option names,
// their deprecated spellings, the exit codes and --log-level.
//
// The same thing has the same name in every tool:
//   --dds-domain N      DDS domain id (0..232)
//   --dds-profile NAME  DDS participant profile of the XML file
//   --device-id ID      a device's id (DeviceInfo.device_id)
//   --model NAME        a robot model: spindle or ulrr
//   --listen ADDRESS    the address a server listens on (its port: --port)
//   --db FILE|URI       a database: a SQLite file or postgresql://...
//   --json              print the results as JSON
//   --log-level LEVEL   error, warning, notice, info (default) or debug
// An old spelling (e.g. --domain, --id, --bind) still works for one release:
// hidden from --help, it sets the same value and prints one line on stderr,
//   rehab-recorder: warning: --domain is deprecated; use --dds-domain
//
// Exit codes, the same in every tool (sysexits.h where one fits), printed in
// every --help footer with the tool's own outcomes:
//   0   ok
//   1..9 the tool's own outcomes (e.g. rehab-review 2: not found), listed in its --help
//   64  usage: a bad option, option value or configuration (EX_USAGE)
//   69  unavailable (EX_UNAVAILABLE): rehab-cmd when DDS cannot be set up
//   70  internal error: a bug (EX_SOFTWARE; device/core/main_guard.hpp)
//   75  temporary failure, restart me: DDS transport fault, publishing stalled (EX_TEMPFAIL;
//       the units' Restart=on-failure); in the footer of the tools with DDS options
//
// Thread safety: set-up code of main only (before threads start).
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "device/core/log.hpp"

namespace rehab::cli {

enum Exit : int {
  kOk = 0,
  kFailed = 1,  // the tool's generic "did not succeed" (its --help says when)
  kUsage = 64,
  kUnavailable = 69,
  kInternal = 70,
  kTempFail = 75,
};

// "Exit codes:" and the shared table with `own` (the tool's codes, one
// "  N   meaning" line each) for the --help footer; `dds`: with 75.
std::string exit_footer(const std::string& own = {}, bool dds = false);

// The shared option names (tests/services/cli check every tool against them).
inline constexpr const char* kDdsDomain = "--dds-domain";
inline constexpr const char* kDdsProfile = "--dds-profile";
inline constexpr const char* kDeviceId = "--device-id";
inline constexpr const char* kModel = "--model";
inline constexpr const char* kListen = "--listen";
inline constexpr const char* kDb = "--db";
inline constexpr const char* kJson = "--json";
inline constexpr const char* kLogLevel = "--log-level";

// The command line of one tool. Owns nothing of the app; lives as long as it.
class Style {
 public:
  // Sets the footer (shared exit codes and `own_exit_codes`), --version is
  // the caller's, adds --log-level to `app`, and initialises rehab::log.
  Style(CLI::App& app, std::string tool, log::Style log_style, const std::string& own_exit_codes = {});

  // Each adds the shared option to `on` (a subcommand, or the app itself),
  // with `deprecated` spellings hidden beside it. `required`: the option or
  // one of its old spellings must be given (checked in parse()).
  // The DDS domain and profile default to $REHAB_DDS_DOMAIN / $REHAB_DDS_PROFILE
  // when set (the units' env files); a malformed domain there is a usage error.
  static constexpr const char* kDomainEnv = "REHAB_DDS_DOMAIN";
  static constexpr const char* kProfileEnv = "REHAB_DDS_PROFILE";
  CLI::Option* dds_domain(CLI::App& on, int& domain, std::vector<std::string> deprecated = {});
  CLI::Option* dds_profile(CLI::App& on, std::string& profile, std::vector<std::string> deprecated = {});
  CLI::Option* device_id(CLI::App& on, std::string& id, const std::string& help, bool required,
                         std::vector<std::string> deprecated = {});
  CLI::Option* device_id(CLI::App& on, std::optional<std::string>& id, const std::string& help,
                         std::vector<std::string> deprecated = {});
  CLI::Option* model(CLI::App& on, std::string& model, bool required, std::vector<std::string> deprecated = {});
  CLI::Option* listen(CLI::App& on, std::string& address, const std::string& help,
                      std::vector<std::string> deprecated = {});
  CLI::Option* db(CLI::App& on, std::string& db, const std::string& help, std::vector<std::string> deprecated = {});
  CLI::Option* json(CLI::App& on, bool& json, const std::string& help = "print the results as JSON");

  // A deprecated spelling of an option of the tool's own (not a shared one),
  // e.g. rehab-recorder's --profile: hidden, same variable, warns when used.
  template <class T>
  void alias(CLI::App& on, const std::string& old_name, const std::string& new_name, T& value) {
    auto* o = on.add_option(old_name, value, "deprecated: use " + new_name)->group("");
    o->each([this, old_name, new_name](const std::string&) { warn_deprecated(old_name, new_name); });
    aliases_.push_back({&on, o, new_name});
  }

  // Parses. nullopt: go on; otherwise exit with this code (0 after --help or
  // --version, kUsage after one line naming the error on stderr).
  std::optional<int> parse(int argc, const char* const* argv);
  // For a tool that calls app.parse() itself: then this, inside its catch of
  // CLI::ParseError (throws CLI::RequiredError for a missing required option).
  void after_parse();

  // One "<tool>: error: ..." line and kUsage, for the tool's own checks.
  int usage_error(const std::string& message) const;

  const std::string& tool() const { return tool_; }

 private:
  void warn_deprecated(const std::string& old_name, const std::string& new_name) const;
  template <class T>
  CLI::Option* add(CLI::App& on, const char* name, T& value, const std::string& help, bool required,
                   const std::vector<std::string>& deprecated, const std::function<void(CLI::Option*)>& configure);

  struct Alias {
    CLI::App* app;
    CLI::Option* option;
    std::string new_name;
  };
  struct Required {
    CLI::App* app;
    CLI::Option* option;
    std::vector<CLI::Option*> aliases;
  };
  CLI::App& app_;
  std::string tool_;
  std::string own_exit_codes_;
  std::string log_level_ = "info";
  std::vector<Alias> aliases_;
  std::vector<std::string> env_errors_;  // malformed environment defaults, raised by after_parse()
  std::vector<Required> required_;
};

}  // namespace rehab::cli
