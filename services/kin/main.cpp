// rehab-kin: kinematics of SPINDLE and the ULRR from the command line.
// Degrees and millimetres at this interface, JSON by default (CSV for
// --batch, trajectories and the sweep), a one-line reason on stderr and a
// non-zero exit code on bad or unreachable input.
#include <exception>
#include <iostream>

#include <CLI/CLI.hpp>

#include "device/kin_cli/cli.hpp"
#include "device/cli/options.hpp"
#include "device/core/log.hpp"
#include "device/core/main_guard.hpp"
#include "device/core/version.hpp"

namespace {

// The tool's own exit code, before the shared ones (device/cli/options.hpp);
// 64 (usage) is also malformed or out-of-range input: a wrong count of
// components, a non-numeric field, --rate-hz 0, a SPINDLE pose with
// x^2 + y^2 > 1, ...
constexpr const char* kOwnExitCodes =
    "  1   unreachable: valid input without a solution (outside the workspace,\n"
    "      no assembly mode, lift beyond its travel, ...)\n";
constexpr const char* kFooter = R"(
64 (usage) is also malformed or out-of-range input: a wrong count of
components, a non-numeric field, --rate-hz 0, a SPINDLE pose with x^2 + y^2 > 1.
--batch reads one CSV line per input line on stdin and prints one CSV line
per input line; a line that fails prints "error,<reason>" and the batch goes
on. The exit code is then the worst of its lines (0 all solved, 1 some
unreachable, 64 some malformed); stderr says how many lines failed.
Numbers are comma-separated without spaces; a leading minus sign works
(--pose -0.1,0,30) and so does the --pose=-0.1,0,30 form.
Conventions: ../shared/docs/kinematics-conventions.md.)";

}  // namespace

static int run_main(int argc, char** argv) {
  using namespace rehab::kincli;
  Io io{std::cin, std::cout, std::cerr};
  try {
    CLI::App app{"rehab-kin: SPINDLE and ULRR kinematics, workspace metrics and exercise trajectories",
                 "rehab-kin"};
    app.set_version_flag("--version", rehab::version::line("rehab-kin"));
    rehab::cli::Style style(app, "rehab-kin", rehab::log::Style::kTool, kOwnExitCodes);
    app.footer(app.get_footer() + kFooter);
    app.require_subcommand(1);
    app.add_flag("--pretty", io.pretty, "indent JSON output");
    std::vector<Command> commands;
    add_spindle_commands(app, commands);
    add_ulrr_commands(app, commands);
    add_trajectory_commands(app, commands);
    try {
      app.parse(argc, argv);
      style.after_parse();
    } catch (const CLI::CallForHelp& e) {
      return app.exit(e);
    } catch (const CLI::CallForVersion& e) {
      return app.exit(e);
    } catch (const CLI::CallForAllHelp& e) {
      return app.exit(e);
    } catch (const CLI::ParseError& e) {
      // Name the command that lacks its subcommand ("rehab-kin spindle: ...").
      std::string path = "rehab-kin";
      const CLI::App* deepest = &app;
      for (bool down = true; down;) {
        down = false;
        for (const CLI::App* sub : deepest->get_subcommands()) {
          path += " " + sub->get_name();
          deepest = sub;
          down = true;
          break;
        }
      }
      const auto subs = deepest->get_subcommands([](const CLI::App*) { return true; });
      if (dynamic_cast<const CLI::RequiredError*>(&e) && !subs.empty() && deepest->get_subcommands().empty()) {
        std::string names;
        for (const CLI::App* s : subs) names += (names.empty() ? "" : " | ") + s->get_name();
        io.err << path << ": choose a command: " << names << " (see --help)\n";
      } else {
        io.err << path << ": " << e.what() << " (see --help)\n";
      }
      return kExitUsage;
    }
    for (const Command& c : commands) {
      if (c.app->parsed()) return c.run(io);
    }
    io.err << "rehab-kin: no command given (see --help)\n";
    return kExitUsage;
  } catch (const std::exception& e) {
    io.err << "rehab-kin: internal error: " << e.what() << '\n';
    return rehab::cli::kInternal;
  }
}

int main(int argc, char** argv) {
  return rehab::guarded_main("rehab-kin", [&] { return run_main(argc, argv); });
}
