#include "device/display/commands.hpp"

#include <cmath>

#include <nlohmann/json.hpp>

#include "device/display/names.hpp"
#include "device/http/boundary.hpp"

namespace rehab::display {

using nlohmann::json;

std::optional<Action> parse_action(std::string_view s) {
  if (s == "pause") return Action::kPause;
  if (s == "resume") return Action::kResume;
  if (s == "stop") return Action::kStop;
  return std::nullopt;
}

std::string_view to_string(Action a) {
  switch (a) {
    case Action::kPause: return "pause";
    case Action::kResume: return "resume";
    case Action::kStop: return "stop";
  }
  return "unknown";
}

msg::CommandKind command_kind(Action a) {
  switch (a) {
    case Action::kPause: return msg::COMMAND_PAUSE;
    case Action::kResume: return msg::COMMAND_RESUME;
    case Action::kStop: return msg::COMMAND_PROTECTIVE_STOP;
  }
  return msg::COMMAND_NONE;
}

namespace {
// At most this many latency samples per report (a page reports about once a second at 60 Hz).
constexpr std::size_t kMaxReportSamples = 1024;

Expected<std::vector<double>, std::string> numbers(const json& j, const char* key) {
  std::vector<double> out;
  if (!j.contains(key)) return out;
  const auto& a = j.at(key);
  if (!a.is_array()) return tl::unexpected(std::string(key) + " must be an array of numbers");
  if (a.size() > kMaxReportSamples)
    return tl::unexpected(std::string(key) + " has more than " + std::to_string(kMaxReportSamples) + " samples");
  out.reserve(a.size());
  for (const auto& v : a) {
    if (!v.is_number()) return tl::unexpected(std::string(key) + " must be an array of numbers");
    const double d = v.get<double>();
    if (std::isfinite(d)) out.push_back(d);
  }
  return out;
}
}  // namespace

Expected<ClientMessage, std::string> parse_client_message(std::string_view text) {
  const json j = json::parse(text.begin(), text.end(), nullptr, false);
  if (j.is_discarded()) return tl::unexpected(std::string("message is not JSON"));
  if (!j.is_object()) return tl::unexpected(std::string("message must be a JSON object"));
  const auto t = j.find("t");
  if (t == j.end() || !t->is_string()) return tl::unexpected(std::string("message has no string field \"t\""));
  const auto type = t->get<std::string>();
  if (type == "command") {
    const auto a = j.find("action");
    if (a == j.end() || !a->is_string()) return tl::unexpected(std::string("command has no string field \"action\""));
    const auto action = parse_action(a->get<std::string>());
    if (!action)
      return tl::unexpected("unknown action \"" + a->get<std::string>() + "\" (expected pause, resume or stop)");
    CommandRequest r;
    r.action = *action;
    if (const auto id = j.find("id"); id != j.end()) {
      if (!id->is_number_integer()) return tl::unexpected(std::string("command id must be an integer"));
      r.id = id->get<std::int64_t>();
    }
    return ClientMessage(r);
  }
  if (type == "latency") {
    LatencyReport r;
    auto f = numbers(j, "frame_ms");
    if (!f) return tl::unexpected(f.error());
    auto g = numbers(j, "render_ms");
    if (!g) return tl::unexpected(g.error());
    r.frame_ms = std::move(*f);
    r.render_ms = std::move(*g);
    return ClientMessage(std::move(r));
  }
  return tl::unexpected("unknown message type \"" + type + "\"");
}

msg::ExerciseCommand make_command(msg::CommandKind kind, const std::string& device_id, std::uint64_t sequence,
                                  const std::string& session_id, std::int64_t utc_ns, std::int64_t mono_ns) {
  msg::ExerciseCommand c;
  c.device_id(device_id);
  c.command_sequence(sequence);
  msg::Stamp st;
  st.utc_ns(utc_ns);
  st.mono_ns(mono_ns);
  c.timestamp(st);
  c.kind(kind);
  c.issuer("display");
  c.session_id(session_id);
  return c;
}

std::string ack_json(std::int64_t id, std::optional<Action> action, std::uint64_t sequence, bool ok,
                     std::string_view error) {
  json j{{"t", "ack"}, {"id", id}, {"ok", ok}};
  if (action) {
    j["action"] = std::string(to_string(*action));
    j["command"] = std::string(name(command_kind(*action)));
  }
  if (ok) j["sequence"] = sequence;
  else j["error"] = std::string(error);
  return http::json_text(j);  // the error may quote what the page sent
}

}  // namespace rehab::display
