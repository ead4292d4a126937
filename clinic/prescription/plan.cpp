// Plan documents, reading: the text of a TOML or JSON plan (limits first,
// then syntax and duplicate keys) as a JSON value, and the field errors'
// text and JSON form. Checking is in plan_check.cpp, conversions in
// plan_convert.cpp, the editor's schema in plan_schema.cpp.
#include "clinic/prescription/plan.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <set>
#include <sstream>
#include <utility>

#include <toml++/toml.h>

#include "clinic/prescription/plan_fields.hpp"
#include "device/core/document_limits.hpp"

namespace rehab::prescription {

using nlohmann::json;

using namespace plan_detail;

namespace {

// Duplicate keys make a JSON document ambiguous: refuse them.
struct DupFinder {
  std::vector<std::set<std::string>> stack;
  std::vector<std::string> path;
  std::optional<std::string> duplicate;
};

json toml_to_json(const toml::node& n) {
  if (const auto* t = n.as_table()) {
    json o = json::object();
    for (const auto& [k, v] : *t) o[std::string(k.str())] = toml_to_json(v);
    return o;
  }
  if (const auto* a = n.as_array()) {
    json arr = json::array();
    for (const auto& v : *a) arr.push_back(toml_to_json(v));
    return arr;
  }
  if (const auto* s = n.as_string()) return s->get();
  if (const auto* i = n.as_integer()) return i->get();
  if (const auto* f = n.as_floating_point()) return f->get();
  if (const auto* b = n.as_boolean()) return b->get();
  if (const auto* d = n.as_date()) {
    char buf[16];
    std::snprintf(buf, sizeof buf, "%04d-%02u-%02u", static_cast<int>(d->get().year), static_cast<unsigned>(d->get().month),
                  static_cast<unsigned>(d->get().day));
    return std::string(buf);
  }
  // Times and date-times are not used by plans; keep them as text so the
  // checker reports them as the wrong type rather than silently dropping them.
  std::ostringstream os;
  if (const auto* t = n.as_time()) {
    os << *t;
  } else if (const auto* dt = n.as_date_time()) {
    os << *dt;
  }
  return os.str();
}

}  // namespace

// ------------------------------------------------------------ public API

std::string describe(const FieldErrors& errors) {
  std::string s;
  for (const auto& e : errors) {
    if (!s.empty()) s += "\n";
    s += (e.path.empty() ? std::string("plan") : e.path) + ": " + e.message;
    if (!e.allowed.empty()) s += " (allowed: " + e.allowed + ")";
  }
  return s;
}

json to_json(const FieldErrors& errors) {
  json a = json::array();
  for (const auto& e : errors) a.push_back({{"path", e.path}, {"message", e.message}, {"allowed", e.allowed}});
  return a;
}

std::string_view to_string(PlanFormat f) noexcept { return f == PlanFormat::kToml ? "toml" : "json"; }
std::optional<PlanFormat> parse_plan_format(std::string_view s) noexcept {
  if (s == "toml") return PlanFormat::kToml;
  if (s == "json") return PlanFormat::kJson;
  return std::nullopt;
}
std::optional<PlanFormat> plan_format_from_path(std::string_view path) noexcept {
  auto ends = [&](std::string_view suffix) {
    return path.size() >= suffix.size() && path.substr(path.size() - suffix.size()) == suffix;
  };
  if (ends(".toml")) return PlanFormat::kToml;
  if (ends(".json")) return PlanFormat::kJson;
  return std::nullopt;
}
Expected<json, FieldErrors> read_plan_document(std::string_view text, PlanFormat format) {
  if (text.size() > kMaxPlanBytes)
    return tl::unexpected(FieldErrors{{"", "the plan document is " + std::to_string(text.size()) + " bytes",
                                       "at most " + std::to_string(kMaxPlanBytes) + " bytes"}});
  // Limits first: the parsers and the trees they build recurse (copies,
  // dumps, destructors), and their error messages quote bytes that may not be
  // UTF-8; the checks do neither and name the line, column and field.
  if (auto lim = format == PlanFormat::kToml ? doc::check_toml(text, doc::kPlanDocument)
                                             : doc::check_json(text, doc::kPlanDocument);
      !lim)
    return tl::unexpected(limit_error(lim.error()));
  json doc;
  if (format == PlanFormat::kToml) {
    try {
      toml::table t = toml::parse(text);
      doc = toml_to_json(t);
    } catch (const toml::parse_error& e) {
      const auto& b = e.source().begin;
      return tl::unexpected(FieldErrors{{"", "TOML syntax error at line " + std::to_string(b.line) + ", column " +
                                                 std::to_string(b.column) + ": " + doc::utf8_safe(e.description()),
                                         ""}});
    }
  } else {
    DupFinder dups;
    json::parser_callback_t cb = [&dups](int /*depth*/, json::parse_event_t ev, json& parsed) {
      switch (ev) {
        case json::parse_event_t::object_start: dups.stack.emplace_back(); break;
        case json::parse_event_t::object_end:
          if (!dups.stack.empty()) dups.stack.pop_back();
          break;
        case json::parse_event_t::key:
          if (!dups.stack.empty() && parsed.is_string()) {
            const auto k = parsed.get<std::string>();
            if (!dups.stack.back().insert(k).second && !dups.duplicate) dups.duplicate = k;
          }
          break;
        default: break;
      }
      return true;
    };
    try {
      doc = json::parse(text.begin(), text.end(), cb, /*allow_exceptions=*/true, /*ignore_comments=*/false);
    } catch (const json::parse_error& e) {
      std::string what = e.what();
      // "[json.exception.parse_error.101] parse error at line 3, column 5: ..." -> "JSON syntax error at line ..."
      if (auto p = what.find("parse error"); p != std::string::npos) what = what.substr(p + 11);
      if (!what.empty() && what[0] == ' ') what.erase(0, 1);
      // The message quotes what was read, which may end inside a character.
      return tl::unexpected(FieldErrors{{"", "JSON syntax error " + doc::utf8_safe(what), ""}});
    } catch (const json::exception& e) {
      // Not expected after the checks above (e.g. out_of_range 406, a number
      // beyond double range): refused all the same, never thrown at the caller.
      return tl::unexpected(FieldErrors{{"", "JSON error: " + doc::utf8_safe(e.what()), ""}});
    }
    if (dups.duplicate)
      return tl::unexpected(FieldErrors{{"", "JSON key \"" + *dups.duplicate + "\" appears twice in one object", ""}});
  }
  if (!doc.is_object())
    return tl::unexpected(FieldErrors{{"", "the plan must be a table/object, got " + std::string(type_name(doc)), ""}});
  return doc;
}

}  // namespace rehab::prescription
