#include "clinic/console/plan_file.hpp"

#include "device/core/document_limits.hpp"

namespace rehab::console {

namespace rx = rehab::prescription;

Expected<PlanFile, PlanFileError> read_plan_file(const std::string& path, std::optional<rx::PlanFormat> format) {
  using Kind = PlanFileError::Kind;
  PlanFile out;
  if (format) {
    out.format = *format;
  } else if (auto f = rx::plan_format_from_path(path)) {
    out.format = *f;
  } else {
    return tl::unexpected(
        PlanFileError{Kind::kUnreadable, "cannot tell the format of " + path + " from its name: use --format toml|json", {}});
  }
  auto text = doc::read_file(path, rx::kMaxPlanBytes, "plan file");
  if (!text) return tl::unexpected(PlanFileError{Kind::kUnreadable, text.error().message, {}});
  auto d = rx::read_plan_document(*text, out.format);
  if (!d) {
    // One line: the first problem (a syntax or limit error is the only one).
    const auto& e = d.error().front();
    std::string what = e.path.empty() ? e.message : e.path + ": " + e.message;
    if (!e.allowed.empty()) what += " (allowed: " + e.allowed + ")";
    return tl::unexpected(PlanFileError{Kind::kMalformed, "plan file " + path + ": " + what, d.error()});
  }
  out.text = std::move(*text);
  return out;
}

}  // namespace rehab::console
