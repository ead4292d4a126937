#pragma once
// Plan documents: the TOML or JSON files therapists write (and the web
// editor's JSON), in human units, and their conversion to a validated SI Plan.
//
// Format (deploy/clinic/README.md has the full reference and examples):
//   model = "ulrr"                      # optional; must match the device
//   notes = "..."                       # optional, <= 512 bytes
//   [limits]   rom_x_mm = [lo, hi], rom_y_mm, rom_z_mm, max_speed_mm_s, max_force_n     (ULRR)
//              rom_x_deg, rom_y_deg, rom_z_deg, max_speed_deg_s, max_force_n, max_torque_nm (SPINDLE)
//   [schedule] sessions_per_day, sessions_per_week, start_date = "YYYY-MM-DD", end_date
//   [[blocks]] mode = "passive_trajectory" | "cooperative_spring" | "admittance"
//                     | "assist_as_needed" | "rom_assessment"
//              and the mode's parameters, repetitions or duration_s, rest_s.
// Every field is checked: unknown fields, wrong types, fields that do not
// apply to the mode or model, missing required fields, and every value
// against the device's capabilities and the plan's own (patient) limits.
// check_plan() reports EVERY offending field with its path (as in
// "blocks[2].speed_mm_s") and the allowed range in the same human units;
// a plan is returned only when there is no error at all.
//
// Thread safety: free functions on values.
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "clinic/prescription/capabilities.hpp"
#include "clinic/prescription/domain.hpp"
#include "device/core/document_limits.hpp"
#include "device/core/result.hpp"

namespace rehab::prescription {

struct FieldError {
  std::string path;     // "blocks[2].speed_mm_s"; "" for the document as a whole
  std::string message;  // what is wrong, one line
  std::string allowed;  // the allowed values or range, e.g. "[10, 150] mm/s"; may be empty
  friend bool operator==(const FieldError&, const FieldError&) = default;
};
using FieldErrors = std::vector<FieldError>;

// "path: message (allowed: ...)" per line.
std::string describe(const FieldErrors& errors);
nlohmann::json to_json(const FieldErrors& errors);

enum class PlanFormat { kToml, kJson };
std::string_view to_string(PlanFormat f) noexcept;
std::optional<PlanFormat> parse_plan_format(std::string_view s) noexcept;  // "toml", "json"
std::optional<PlanFormat> plan_format_from_path(std::string_view path) noexcept;  // by extension

// Maximum plan document size accepted (bytes).
inline constexpr std::size_t kMaxPlanBytes = doc::kPlanDocument.max_bytes;

// Syntax only: the document as a JSON value (TOML tables become objects,
// TOML dates "YYYY-MM-DD" strings). Errors: one entry with the line and
// column of the problem; duplicate JSON keys are errors too. The limits of
// doc::kPlanDocument are checked on the text first (nesting depth, string
// and array sizes, numbers beyond double range, UTF-8): their error names
// the field's path too ("blocks[0].speed_mm_s") and the text is never parsed.
// Never throws.
Expected<nlohmann::json, FieldErrors> read_plan_document(std::string_view text, PlanFormat format);

struct PlanCheck {
  std::optional<Plan> plan;  // set only when errors is empty
  FieldErrors errors;
  bool ok() const noexcept { return errors.empty() && plan.has_value(); }
};

// Validates a document against a device and converts it to SI (a document
// beyond doc::kPlanDocument's depth, string or array limits gets one error
// naming where, checked without recursion). now_utc_ns
// gives the default schedule start: the UTC date of now_utc_ns (the clinic
// passes 00:00 UTC of the patient's local date, so "today" is theirs). Parameters the document leaves
// out get their documented defaults (the paper's size and speed, the ADL
// preset), so the Plan holds exactly what the device will run.
PlanCheck check_plan(const nlohmann::json& document, const DeviceCaps& caps, std::int64_t now_utc_ns);

// Re-validates an SI plan (e.g. a stored one against a device's current
// capabilities): the same checks, reported on the plan's document form.
PlanCheck recheck_plan(const Plan& plan, const DeviceCaps& caps);

// The document form of a plan (human units, every parameter explicit);
// check_plan() of it gives the plan back (to 9 significant digits).
nlohmann::json plan_to_document(const Plan& plan);

// Lossless SI form for storage ("si-plan/1"); the reverse refuses anything
// it does not recognise.
nlohmann::json plan_to_storage(const Plan& plan);
Result<Plan> plan_from_storage(const nlohmann::json& j);

// The fields a plan document may hold for a model, with their units: the
// web editor builds its form from this (GET /api/models/<model>).
nlohmann::json plan_schema(const DeviceCaps& caps);

}  // namespace rehab::prescription
