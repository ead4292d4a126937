#pragma once
// rehab-kin internals: exit codes, typed command errors, number lists and
// the --batch driver shared by the SPINDLE, ULRR and trajectory commands.
//
// Units at this edge: degrees and millimetres (SPINDLE x, y: components of
// the unit handle axis, dimensionless). Everything inside is SI.
#include <functional>
#include <iosfwd>
#include <string>
#include <string_view>
#include <vector>

#include "device/core/result.hpp"

namespace CLI {
class App;
}

namespace rehab::kincli {

// Exit codes (also in --help).
enum ExitCode : int {
  kExitOk = 0,
  kExitUnreachable = 1,  // valid input without a solution (unreachable, no assembly mode, ...)
  kExitUsage = 64,       // malformed or out-of-range input, bad options (EX_USAGE, device/cli/options.hpp)
};

struct CliError {
  int code = kExitUsage;
  std::string message;  // one line
};
template <class T>
using CliResult = Expected<T, CliError>;
using CliStatus = Expected<void, CliError>;

inline tl::unexpected<CliError> usage_error(std::string m) {
  return tl::unexpected<CliError>(CliError{kExitUsage, std::move(m)});
}
inline tl::unexpected<CliError> unreachable_error(std::string m) {
  return tl::unexpected<CliError>(CliError{kExitUnreachable, std::move(m)});
}

struct Io {
  std::istream& in;
  std::ostream& out;
  std::ostream& err;
  bool pretty = false;  // indented JSON
};

// A command chosen on the command line, run after parsing.
using Runner = std::function<int(Io&)>;
struct Command {
  CLI::App* app = nullptr;
  Runner run;
};

void add_spindle_commands(CLI::App& parent, std::vector<Command>& commands);
void add_ulrr_commands(CLI::App& parent, std::vector<Command>& commands);
void add_trajectory_commands(CLI::App& parent, std::vector<Command>& commands);

// Parses "a,b,c": finite decimal numbers separated by commas (spaces around
// a field allowed). `what` names the input in errors ("--pose"; empty for
// a batch line, which run_batch prefixes with its number), `counts`
// the accepted numbers of fields, `fields` their names ("X,Y,PHI_DEG").
CliResult<std::vector<double>> parse_numbers(std::string_view text, std::string_view what,
                                             std::initializer_list<std::size_t> counts,
                                             std::string_view fields);

// Shortest-enough decimal form for CSV (12 significant digits, no "-0").
std::string num(double v);

// --batch: one CSV line out per line in. `solve` returns the output line or
// an error; a failing line prints "error,line N: <reason>" (commas in the
// reason become semicolons) and the batch goes on; an empty line fails. Returns the worst exit code of
// any line (0 when all solved, 1 when some were unreachable, 2 when some were
// malformed) and reports the failure count on stderr.
int run_batch(Io& io,
              const std::function<CliResult<std::string>(std::string_view line, std::size_t line_no)>& solve);

// The error printed for `rehab-kin` on stderr: "rehab-kin: <message>".
int report(Io& io, const CliError& e);

}  // namespace rehab::kincli
