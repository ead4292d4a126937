#pragma once
// Fuzz entry point of the plan reader (built with REHAB_FUZZ as
// fuzz_plan_reader, replayed by test_plan_corpus in every build): the input
// is read as a TOML and as a JSON plan text, and whatever is accepted goes
// through the full validation against both device models.
//
// Invariants: nothing throws; a refusal has at least one error and every
// message is UTF-8 (errors end up in JSON responses); an accepted document
// is within doc::kPlanDocument and dumps; a validated plan's document form
// validates again (the documented round trip), so does recheck_plan(), and
// its storage form reads back.
#include <cstddef>
#include <cstdint>
#include <exception>
#include <string_view>

#include <nlohmann/json.hpp>

#include "clinic/prescription/plan.hpp"
#include "device/core/document_limits.hpp"
#include "tests/support/fuzz_check.hpp"

namespace rehab::prescription::fuzz {

inline void check_errors(const FieldErrors& errors) {
  REHAB_FUZZ_CHECK(!errors.empty(), "a refusal without an error");
  for (const auto& e : errors) {
    REHAB_FUZZ_CHECK(doc::check_utf8(e.path) && doc::check_utf8(e.message) && doc::check_utf8(e.allowed),
                     "an error message that is not UTF-8");
  }
  (void)to_json(errors).dump();
}

inline void validate(const nlohmann::json& document) {
  constexpr std::int64_t kNow = 1'741'000'000'000'000'000;  // 2025-03-03
  for (DeviceModel m : {DeviceModel::kUlrr, DeviceModel::kSpindle}) {
    const DeviceCaps caps = default_caps(m);
    const PlanCheck c = check_plan(document, caps, kNow);
    REHAB_FUZZ_CHECK(c.ok() == c.errors.empty(), "check_plan: a plan and errors, or neither");
    if (!c.ok()) {
      check_errors(c.errors);
      continue;
    }
    const nlohmann::json back = plan_to_document(*c.plan);
    (void)back.dump();
    REHAB_FUZZ_CHECK(check_plan(back, caps, kNow).ok(), "the document form of a valid plan does not validate");
    REHAB_FUZZ_CHECK(recheck_plan(*c.plan, caps).ok(), "recheck_plan refuses a plan check_plan accepted");
    REHAB_FUZZ_CHECK(plan_from_storage(plan_to_storage(*c.plan)).has_value(), "the storage form does not read back");
  }
}

inline void fuzz_plan(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  for (PlanFormat f : {PlanFormat::kToml, PlanFormat::kJson}) {
    try {
      const auto d = read_plan_document(text, f);
      if (!d) {
        check_errors(d.error());
        continue;
      }
      REHAB_FUZZ_CHECK(d->is_object(), "an accepted plan that is not an object");
      REHAB_FUZZ_CHECK(doc::check_tree(*d, doc::kPlanDocument).has_value(), "an accepted plan beyond the limits");
      (void)d->dump();
      validate(*d);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "exception: %s\n", e.what());
      REHAB_FUZZ_CHECK(false, "the plan reader threw");
    }
  }
}

}  // namespace rehab::prescription::fuzz
