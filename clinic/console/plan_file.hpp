#pragma once
// The plan files rehab-console sends (prescribe, validate): read and checked
// on the console's side before anything is sent, so a hostile or broken file
// gets one clear message naming the file and the problem, as the clinic
// would name it: larger than the plan limit (refused before it is read
// whole), bytes that are not UTF-8, nesting, numbers beyond double range, or
// a syntax error, each with line and column (and field where there is one).
//
// Thread safety: a free function.
#include <optional>
#include <string>

#include "clinic/prescription/plan.hpp"
#include "device/core/result.hpp"

namespace rehab::console {

struct PlanFile {
  std::string text;
  prescription::PlanFormat format = prescription::PlanFormat::kToml;
};

struct PlanFileError {
  enum class Kind {
    kUnreadable,  // missing, unreadable, larger than the limit, format unknown
    kMalformed,   // read, but not a plan document (the clinic's 422)
  };
  Kind kind = Kind::kUnreadable;
  std::string message;  // one line: "plan file x.json: ..."
  prescription::FieldErrors fields;  // kMalformed: the document's errors
};

// format: as given (--format), else from the file name (.toml, .json).
Expected<PlanFile, PlanFileError> read_plan_file(const std::string& path,
                                                 std::optional<prescription::PlanFormat> format);

}  // namespace rehab::console
