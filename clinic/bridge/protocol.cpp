#include "clinic/bridge/protocol.hpp"

#include <nlohmann/json.hpp>

#include "device/http/boundary.hpp"

namespace rehab::bridge::foxglove {

using nlohmann::json;

namespace {

constexpr std::size_t kMaxEntries = 1024;

void put_u32(std::string& out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xFFU));
}
void put_u64(std::string& out, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xFFU));
}

Result<std::uint32_t> id_of(const json& j, const char* field, const char* what) {
  if (!j.is_object() || !j.contains(field)) return error(std::string(what) + " has no \"" + field + "\"");
  const auto& v = j[field];
  if (!v.is_number_integer() && !v.is_number_unsigned())
    return error(std::string(what) + ": \"" + field + "\" must be an integer");
  if (v.is_number_unsigned()) {
    const auto u = v.get<std::uint64_t>();
    if (u > 0xFFFFFFFFu) return error(std::string(what) + ": \"" + field + "\" must lie in 0..4294967295");
    return static_cast<std::uint32_t>(u);
  }
  const auto s = v.get<std::int64_t>();
  if (s < 0 || s > 0xFFFFFFFFLL) return error(std::string(what) + ": \"" + field + "\" must lie in 0..4294967295");
  return static_cast<std::uint32_t>(s);
}

}  // namespace

std::string server_info(std::string_view name, std::string_view session_id,
                        const std::map<std::string, std::string>& metadata) {
  json j{{"op", "serverInfo"},
         {"name", std::string(name)},
         {"capabilities", json::array()},
         {"metadata", metadata},
         {"sessionId", std::string(session_id)}};
  return http::json_text(j);
}

std::string advertise(const std::vector<Channel>& channels) {
  json list = json::array();
  for (const auto& c : channels)
    list.push_back({{"id", c.id},
                    {"topic", c.topic},
                    {"encoding", c.encoding},
                    {"schemaName", c.schema_name},
                    {"schema", c.schema},
                    {"schemaEncoding", c.schema_encoding}});
  return http::json_text(json{{"op", "advertise"}, {"channels", std::move(list)}});
}

std::string unadvertise(const std::vector<std::uint32_t>& channel_ids) {
  return http::json_text(json{{"op", "unadvertise"}, {"channelIds", channel_ids}});
}

std::string status(StatusLevel level, std::string_view message) {
  return http::json_text(json{{"op", "status"}, {"level", static_cast<int>(level)}, {"message", std::string(message)}});
}

std::string message_data(std::uint32_t subscription_id, std::uint64_t timestamp_ns, std::string_view payload) {
  std::string out;
  out.reserve(13 + payload.size());
  out.push_back(static_cast<char>(kMessageData));
  put_u32(out, subscription_id);
  put_u64(out, timestamp_ns);
  out.append(payload);
  return out;
}

Result<ClientRequest> parse_client_message(std::string_view text) {
  const json j = json::parse(text, nullptr, false);
  if (j.is_discarded()) return error("not a JSON message");
  if (!j.is_object()) return error("a message must be a JSON object");
  const auto op = j.find("op");
  if (op == j.end() || !op->is_string()) return error("message has no string \"op\"");
  // Echoed in errors: a bounded prefix.
  const auto name = op->get<std::string>().substr(0, 64);
  if (name == "subscribe") {
    const auto list = j.find("subscriptions");
    if (list == j.end() || !list->is_array()) return error("subscribe: \"subscriptions\" must be an array");
    if (list->size() > kMaxEntries) return error("subscribe: more than 1024 subscriptions in one message");
    Subscribe s;
    for (const auto& e : *list) {
      auto id = id_of(e, "id", "subscribe: a subscription");
      if (!id) return tl::unexpected(id.error());
      auto ch = id_of(e, "channelId", "subscribe: a subscription");
      if (!ch) return tl::unexpected(ch.error());
      s.subscriptions.push_back({*id, *ch});
    }
    return ClientRequest(std::move(s));
  }
  if (name == "unsubscribe") {
    const auto list = j.find("subscriptionIds");
    if (list == j.end() || !list->is_array()) return error("unsubscribe: \"subscriptionIds\" must be an array");
    if (list->size() > kMaxEntries) return error("unsubscribe: more than 1024 ids in one message");
    Unsubscribe u;
    for (const auto& e : *list) {
      auto id = id_of(json{{"id", e}}, "id", "unsubscribe: a subscription id");
      if (!id) return tl::unexpected(id.error());
      u.subscription_ids.push_back(*id);
    }
    return ClientRequest(std::move(u));
  }
  if (name == "advertise" || name == "unadvertise")
    return error("\"" + name + "\" refused: this bridge is read-only (no clientPublish capability)");
  return error("\"" + name + "\" is not supported by this server (capabilities: none)");
}

}  // namespace rehab::bridge::foxglove
