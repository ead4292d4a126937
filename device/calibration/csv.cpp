#include "device/calibration/csv.hpp"

#include <charconv>
#include <cmath>
#include <filesystem>
#include <system_error>

namespace rehab::calib::csv {
namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

bool skippable(std::string_view line) {
  line = trim(line);
  return line.empty() || line.front() == '#';
}

}  // namespace

std::optional<double> parse_number(std::string_view cell) {
  cell = trim(cell);
  if (!cell.empty() && cell.front() == '+') cell.remove_prefix(1);
  if (cell.empty()) return std::nullopt;
  double v = 0.0;
  const auto [end, ec] = std::from_chars(cell.data(), cell.data() + cell.size(), v);
  if (ec != std::errc{} || end != cell.data() + cell.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

std::string shown(std::string_view cell) {
  std::string out;
  for (std::size_t i = 0; i < cell.size() && i < 40; ++i) {
    const auto c = static_cast<unsigned char>(cell[i]);
    out.push_back(c >= 0x20 && c < 0x7F ? static_cast<char>(c) : '?');
  }
  if (cell.size() > 40) out += "...";
  return out;
}

Status check_file_size(const std::string& path, const doc::CsvLimits& limits) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return {};
  const auto size = std::filesystem::file_size(path, ec);
  if (!ec && size > limits.max_bytes)
    return error(path + ": the file is " + std::to_string(size) + " bytes, larger than the limit of " +
                 std::to_string(limits.max_bytes) + " bytes");
  return {};
}

Reader::Reader(std::istream& in, std::string source, doc::CsvLimits limits)
    : in_(in), source_(std::move(source)), limits_(limits) {}

bool Reader::read_line() {
  text_.clear();
  std::streambuf* sb = in_.rdbuf();
  if (sb == nullptr || !in_.good()) return false;
  for (;;) {
    const int c = sb->sbumpc();
    if (c == std::char_traits<char>::eof()) {
      in_.setstate(std::ios::eofbit);
      if (text_.empty()) return false;
      break;
    }
    if (++bytes_ > limits_.max_bytes) {
      error_ = Error::msg(source_ + ": larger than " + std::to_string(limits_.max_bytes) + " bytes (at line " +
                          std::to_string(line_ + 1) + ")");
      return false;
    }
    if (c == '\n') break;
    if (text_.size() >= limits_.max_line_bytes) {
      error_ = Error::msg(source_ + ":" + std::to_string(line_ + 1) + ": the line is longer than " +
                          std::to_string(limits_.max_line_bytes) + " bytes");
      return false;
    }
    text_.push_back(static_cast<char>(c));
  }
  ++line_;
  return true;
}

std::string Reader::where() const { return source_ + ":" + std::to_string(line_); }

bool Reader::split(const std::string& text) {
  cells_.clear();
  std::string cur;
  bool quoted = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (quoted) {
      if (c == '"' && i + 1 < text.size() && text[i + 1] == '"') {
        cur += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        cur += c;
      }
    } else if (c == '"' && trim(cur).empty()) {
      cur.clear();
      quoted = true;
    } else if (c == ',') {
      cells_.emplace_back(trim(cur));
      cur.clear();
    } else {
      cur += c;
    }
  }
  if (quoted) return false;
  cells_.emplace_back(trim(cur));
  return true;
}

Status Reader::read_header() {
  while (read_line()) {
    if (line_ == 1 && text_.size() >= 3 && text_.compare(0, 3, "\xEF\xBB\xBF") == 0) text_.erase(0, 3);
    if (skippable(text_)) continue;
    if (!split(text_)) return error(where() + ": unterminated quote in the header");
    header_ = cells_;
    for (std::size_t i = 0; i < header_.size(); ++i) {
      if (header_[i].empty()) return error(where() + ": header column " + std::to_string(i + 1) + " has no name");
      for (std::size_t j = 0; j < i; ++j)
        if (header_[j] == header_[i]) return error(where() + ": header names column '" + shown(header_[i]) + "' twice");
    }
    return {};
  }
  if (error_) return tl::unexpected(*error_);
  if (in_.bad()) return error(source_ + ": read error");
  return error(source_ + ": empty input (no header line)");
}

std::optional<std::size_t> Reader::column(std::string_view name) const {
  for (std::size_t i = 0; i < header_.size(); ++i)
    if (header_[i] == name) return i;
  return std::nullopt;
}

Result<std::vector<std::size_t>> Reader::require(const std::vector<std::string_view>& names) const {
  std::vector<std::size_t> idx;
  std::string missing;
  for (const auto n : names) {
    if (auto c = column(n)) {
      idx.push_back(*c);
    } else {
      missing += (missing.empty() ? "" : ", ") + std::string(n);
    }
  }
  if (!missing.empty()) {
    std::string expected;
    for (const auto n : names) expected += (expected.empty() ? "" : ",") + std::string(n);
    return error(source_ + ": missing column(s) " + missing + " (expected header " + expected + ")");
  }
  return idx;
}

bool Reader::next() {
  if (error_) return false;
  while (read_line()) {
    if (skippable(text_)) continue;
    if (!split(text_)) {
      error_ = Error::msg(where() + ": unterminated quote");
      return false;
    }
    if (cells_.size() != header_.size()) {
      error_ = Error::msg(where() + ": " + std::to_string(cells_.size()) + " cells where the header has " +
                          std::to_string(header_.size()));
      return false;
    }
    return true;
  }
  if (!error_ && in_.bad()) error_ = Error::msg(source_ + ": read error after line " + std::to_string(line_));
  return false;
}

std::string_view Reader::cell(std::size_t col) const {
  return col < cells_.size() ? std::string_view(cells_[col]) : std::string_view{};
}

Result<double> Reader::number(std::size_t col) const {
  const std::string_view c = cell(col);
  const std::string name = col < header_.size() ? shown(header_[col]) : std::to_string(col + 1);
  if (c.empty()) return error(where() + ": column " + name + " is empty");
  if (auto v = parse_number(c)) return *v;
  return error(where() + ": column " + name + ": '" + shown(c) + "' is not a finite number");
}

}  // namespace rehab::calib::csv
