// rehab-kin: kinematics of SPINDLE and the ULRR from the command line.
// Degrees and millimetres at this interface, JSON by default (CSV for
// --batch, trajectories and the sweep; --json makes those JSON too), a
// one-line reason on stderr and a non-zero exit code on bad or unreachable input.
#include <cstdlib>
#include <exception>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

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
--json: every result as one JSON document; the CSV outputs become an array
(sweep, trajectories: one object per row, keyed by the CSV header; --batch:
one element per input line, the numbers as an array or {"error": reason}).
Conventions: ../shared/docs/kinematics-conventions.md.)";

// The CSV a command printed as JSON (see kFooter); JSON passes unchanged.
// Numeric fields become numbers, other fields strings.
std::string csv_as_json(const std::string& text, bool pretty) {
  std::size_t first = text.find_first_not_of(" \t\r\n");
  if (first != std::string::npos && (text[first] == '{' || text[first] == '[')) return text;
  auto fields = [](const std::string& line) {
    std::vector<std::string> f;
    std::string cur;
    for (char ch : line) {
      if (ch == ',') {
        f.push_back(cur);
        cur.clear();
      } else if (ch != '\r') {
        cur += ch;
      }
    }
    f.push_back(cur);
    return f;
  };
  auto value = [](const std::string& field) -> nlohmann::json {
    if (field.empty()) return field;
    char* end = nullptr;
    const double v = std::strtod(field.c_str(), &end);
    if (end == field.c_str() + field.size()) return v;
    return field;
  };
  std::istringstream in(text);
  std::vector<std::string> header;
  nlohmann::json rows = nlohmann::json::array();
  bool first_line = true;
  for (std::string line; std::getline(in, line);) {
    const auto f = fields(line);
    if (first_line) {
      first_line = false;
      // A header names its columns; a batch line starts with a number or "error".
      if (value(f[0]).is_string() && f[0] != "error") {
        header = f;
        continue;
      }
    }
    if (!header.empty()) {
      nlohmann::json row = nlohmann::json::object();
      for (std::size_t i = 0; i < f.size() && i < header.size(); ++i) row[header[i]] = value(f[i]);
      rows.push_back(std::move(row));
    } else if (f[0] == "error") {
      rows.push_back({{"error", line.substr(line.find(',') + 1)}});
    } else {
      nlohmann::json numbers = nlohmann::json::array();
      for (const auto& x : f) numbers.push_back(value(x));
      rows.push_back(std::move(numbers));
    }
  }
  return (pretty ? rows.dump(2) : rows.dump()) + "\n";
}

}  // namespace

static int run_main(int argc, char** argv) {
  using namespace rehab::kincli;
  // With --json the command writes here, and main converts what it wrote.
  std::ostringstream captured;
  bool json = false;
  Io io{std::cin, std::cout, std::cerr};
  try {
    CLI::App app{"rehab-kin: SPINDLE and ULRR kinematics, workspace metrics and exercise trajectories",
                 "rehab-kin"};
    app.set_version_flag("--version", rehab::version::line("rehab-kin"));
    rehab::cli::Style style(app, "rehab-kin", rehab::log::Style::kTool, kOwnExitCodes);
    app.footer(app.get_footer() + kFooter);
    app.require_subcommand(1);
    app.fallthrough();  // --json, --pretty and --log-level may follow the command
    app.add_flag("--pretty", io.pretty, "indent JSON output");
    style.json(app, json,
               "print every result as JSON (CSV outputs as an array: see below; ik, fk and workspace print JSON anyway)");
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
      if (!c.app->parsed()) continue;
      if (!json) return c.run(io);
      Io buffered{io.in, captured, io.err, io.pretty};
      const int rc = c.run(buffered);
      std::cout << csv_as_json(captured.str(), io.pretty) << std::flush;
      return rc;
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
