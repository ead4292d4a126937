#pragma once
// Minimal CSV reading for calibration inputs: a header row naming the
// columns, then data rows. Separator ','; cells are trimmed; a cell may be
// wrapped in double quotes (as some motion-capture exports do); lines that
// are blank or start with '#' are skipped. Every error names the source and
// the 1-based line. Inputs are bounded (doc::kCalibrationCsv by default): a
// line longer than max_line_bytes, or more than max_bytes in all, stops the
// reader with an error, before such a line is held in memory whole; cells
// quoted in messages are shortened and non-printable bytes shown as '?'.
//
// Not for the real-time path (allocates). A Reader is used by one thread.
#include <cstddef>
#include <istream>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "device/core/document_limits.hpp"
#include "device/core/result.hpp"

namespace rehab::calib::csv {

// Parses a finite decimal number (locale-independent). nullopt on anything
// else, "nan" and "inf" included.
std::optional<double> parse_number(std::string_view cell);

// A cell as messages quote it: at most 40 bytes, bytes outside printable
// ASCII shown as '?' (a cell may hold anything, messages must stay text).
std::string shown(std::string_view cell);

// Refuses a file larger than limits.max_bytes before it is read; the error
// names the file and the limit. Other files (pipes) are bounded by the Reader.
Status check_file_size(const std::string& path, const doc::CsvLimits& limits = doc::kCalibrationCsv);

class Reader {
 public:
  // `source` names the input in messages (a file name, "<stdin>", ...).
  Reader(std::istream& in, std::string source, doc::CsvLimits limits = doc::kCalibrationCsv);

  // Reads the header: the first line that is not blank or a comment.
  Status read_header();
  const std::vector<std::string>& header() const { return header_; }
  // Index of a header column; nullopt when absent.
  std::optional<std::size_t> column(std::string_view name) const;
  // The indices of `names`, or an error listing every missing column.
  Result<std::vector<std::size_t>> require(const std::vector<std::string_view>& names) const;

  // Advances to the next data row. Returns false at the end of input, or on
  // a row whose cell count differs from the header's (then failure() is set).
  bool next();
  // Set when next() stopped on a malformed row or a read failure.
  const std::optional<Error>& failure() const { return error_; }

  std::size_t line() const { return line_; }
  std::string_view cell(std::size_t col) const;
  bool empty(std::size_t col) const { return cell(col).empty(); }
  // The cell as a finite number; an error naming line and column when it is
  // not one. Empty cells are an error too (check empty() first where allowed).
  Result<double> number(std::size_t col) const;
  // "<source>:<line>", for messages.
  std::string where() const;

 private:
  bool split(const std::string& text);
  // One line into text_ (without '\n'); false at the end of input or on a
  // limit (error_ set).
  bool read_line();

  std::istream& in_;
  std::string source_;
  std::vector<std::string> header_;
  std::vector<std::string> cells_;
  std::string text_;
  std::size_t line_ = 0;
  std::size_t bytes_ = 0;
  doc::CsvLimits limits_;
  std::optional<Error> error_;
};

}  // namespace rehab::calib::csv
