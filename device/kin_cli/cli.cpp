// rehab-kin shared helpers: number lists, CSV formatting, the batch driver.
#include "device/kin_cli/cli.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <istream>
#include <ostream>

namespace rehab::kincli {

namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

std::string counts_text(std::initializer_list<std::size_t> counts) {
  std::string t;
  std::size_t i = 0;
  for (std::size_t c : counts) {
    if (i > 0) t += i + 1 == counts.size() ? " or " : ", ";
    t += std::to_string(c);
    ++i;
  }
  return t;
}

}  // namespace

CliResult<std::vector<double>> parse_numbers(std::string_view text, std::string_view what,
                                             std::initializer_list<std::size_t> counts,
                                             std::string_view fields) {
  std::vector<double> values;
  std::vector<std::string_view> parts;
  std::string_view rest = text;
  while (true) {
    const std::size_t comma = rest.find(',');
    parts.push_back(trim(rest.substr(0, comma)));
    if (comma == std::string_view::npos) break;
    rest.remove_prefix(comma + 1);
  }
  const std::string head = what.empty() ? std::string() : std::string(what) + ": ";
  if (std::find(counts.begin(), counts.end(), parts.size()) == counts.end()) {
    if (trim(text).empty()) return usage_error(head + "empty input; expected " + std::string(fields));
    return usage_error(head + "expected " + counts_text(counts) + " comma-separated numbers " +
                       std::string(fields) + " but got " + std::to_string(parts.size()) +
                       (parts.size() == 1 ? " field" : " fields"));
  }
  for (std::size_t i = 0; i < parts.size(); ++i) {
    const std::string_view p = parts[i];
    double v = 0.0;
    // from_chars has no leading '+': accept it as people write it.
    const std::string_view digits = !p.empty() && p.front() == '+' ? p.substr(1) : p;
    const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), v);
    if (p.empty() || digits.empty() || ec != std::errc() || end != digits.data() + digits.size()) {
      return usage_error(head + "field " + std::to_string(i + 1) + " '" + std::string(p) +
                         "' is not a number");
    }
    if (!std::isfinite(v)) {
      return usage_error(head + "field " + std::to_string(i + 1) + " '" + std::string(p) + "' is not finite");
    }
    values.push_back(v);
  }
  return values;
}

std::string num(double v) {
  if (v == 0.0) v = 0.0;  // no "-0"
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.12g", v);
  return buf;
}

int run_batch(Io& io, const std::function<CliResult<std::string>(std::string_view, std::size_t)>& solve) {
  int worst = kExitOk;
  std::size_t lines = 0;
  std::size_t failed = 0;
  std::string line;
  while (std::getline(io.in, line)) {
    ++lines;
    const std::string_view l = trim(line);
    CliResult<std::string> r = l.empty() ? usage_error("empty line") : solve(l, lines);
    if (r) {
      io.out << *r << '\n';
      continue;
    }
    ++failed;
    worst = std::max(worst, r.error().code);
    std::string reason = "line " + std::to_string(lines) + ": " + r.error().message;
    std::replace(reason.begin(), reason.end(), ',', ';');
    std::replace(reason.begin(), reason.end(), '\n', ' ');
    io.out << "error," << reason << '\n';
  }
  io.out.flush();
  if (failed > 0) {
    io.err << "rehab-kin: " << failed << " of " << lines << " lines failed\n";
  }
  return worst;
}

int report(Io& io, const CliError& e) {
  io.err << "rehab-kin: " << e.message << '\n';
  return e.code;
}

}  // namespace rehab::kincli
