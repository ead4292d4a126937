#include "clinic/bridge/bridge.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "device/core/clock.hpp"
#include "device/core/log.hpp"
#include "clinic/bridge/protocol.hpp"
#include "device/websocket/ws_server.hpp"
#include "device/http/boundary.hpp"

namespace rehab::bridge {

namespace ch = review::channels;
using namespace std::chrono_literals;

namespace {

std::uint64_t ns_since_epoch(std::int64_t t) { return static_cast<std::uint64_t>(std::max<std::int64_t>(t, 0)); }

template <class Sample>
std::string device_of(const Sample& s) {
  return s.device_id().to_string();
}

constexpr ch::Channel kSchemaOf[] = {ch::Channel::kState, ch::Channel::kEvents, ch::Channel::kFaults,
                                     ch::Channel::kTf, ch::Channel::kLog};

}  // namespace

Bridge::Bridge(BridgeOptions opt) : opt_(std::move(opt)) {
  session_id_ = std::to_string(utc_ns());
  for (auto c : kSchemaOf) schemas_.push_back(ch::schema(c));
}

Result<std::unique_ptr<Bridge>> Bridge::start(BridgeOptions opt) {
  if (!opt.device_id.empty())
    if (auto ok = dds::partition::check_device_id(opt.device_id); !ok) return tl::unexpected(ok.error());
  if (!(opt.max_rate_hz >= 1.0 && opt.max_rate_hz <= 10000.0))
    return error("the /state rate limit must lie in 1..10000 Hz, got " + std::to_string(opt.max_rate_hz));
  if (opt.max_queue_messages < 1) return error("the client queue must hold at least 1 message");
  if (opt.max_clients < 1) return error("at least 1 client must be allowed");
  for (const auto& h : opt.allowed_hosts)
    if (auto why = http::check_host_name(h); !why.empty()) return error("allowed host " + why);
  std::unique_ptr<Bridge> b(new Bridge(std::move(opt)));
  if (!b->opt_.device_id.empty()) {
    // One device: its channels exist from the start, so a client sees them
    // (and can lay out its panels) before the device comes up.
    std::lock_guard<std::mutex> lock(b->mu_);
    b->device_locked(b->opt_.device_id);
  }
  if (auto ok = b->setup_ws(); !ok) return tl::unexpected(ok.error());
  if (auto ok = b->setup_dds(); !ok) return tl::unexpected(ok.error());
  b->dds_thread_ = std::thread([p = b.get()] { p->dds_loop(); });
  return b;
}

Bridge::~Bridge() {
  stop_ = true;
  if (dds_thread_.joinable()) dds_thread_.join();
  ws_.reset();  // joins the WebSocket thread, the last user of the handlers
}

int Bridge::port() const { return ws_ ? ws_->port() : 0; }

Status Bridge::setup_dds() {
  auto opts = opt_.dds;
  if (opts.name.empty()) opts.name = opt_.device_id.empty() ? "rehab-bridge" : "rehab-bridge/" + opt_.device_id;
  auto p = dds::Participant::create(opts);
  if (!p) return tl::unexpected(p.error());
  participant_ = std::move(*p);
  // Permissions model (docs/deployment.md): the device's partition, or every
  // device's as the clinic-side readers. Readers only: nothing is written.
  const dds::EndpointOptions where{
      .partitions = {opt_.device_id.empty() ? std::string(dds::partition::kAllDevices)
                                            : dds::partition::device(opt_.device_id)}};
  auto sr = participant_->reader<msg::DeviceStatePubSubType>(dds::topic::kDeviceState, "device_state", where);
  if (!sr) return tl::unexpected(sr.error());
  state_reader_ = std::move(*sr);
  auto er = participant_->reader<msg::SessionEventPubSubType>(dds::topic::kSessionEvent, "session_event", where);
  if (!er) return tl::unexpected(er.error());
  event_reader_ = std::move(*er);
  auto fr = participant_->reader<msg::FaultEventPubSubType>(dds::topic::kFault, "fault", where);
  if (!fr) return tl::unexpected(fr.error());
  fault_reader_ = std::move(*fr);
  return {};
}

std::string Bridge::admit(const std::string& host, const std::string& origin, int port) const {
  const http::HostAllowList hosts(opt_.bind_address, port, opt_.allowed_hosts);
  if (!hosts.allows(host))
    return "Host not allowed: " + host + " (this bridge answers " + hosts.describe() + "; more with --allowed-host)";
  // A browser page of any site could otherwise open ws://127.0.0.1 and read
  // the live data: browsers send their page's Origin, other clients none.
  if (!origin.empty() && std::find(opt_.allowed_origins.begin(), opt_.allowed_origins.end(), origin) ==
                             opt_.allowed_origins.end())
    return "Origin not allowed: " + origin + " (browser pages are admitted with --allowed-origin)";
  return {};
}

Status Bridge::setup_ws() {
  display::WsServer::Options o;
  o.bind_address = opt_.bind_address;
  o.port = opt_.port;
  o.path = "/";
  o.admit = [this](const std::string& host, const std::string& origin, int port) { return admit(host, origin, port); };
  o.max_clients = opt_.max_clients;
  o.subprotocol = std::string(foxglove::kSubprotocol);
  o.max_stream_messages = opt_.max_queue_messages;
  // Reliable messages are mostly advertisements, each carrying the OMG IDL
  // of its channel (about 15 kB; 5 channels per device): room for a few
  // hundred devices before a client that does not read them is closed.
  o.max_queued_bytes = 16U << 20;
  o.socket_send_buffer_bytes = opt_.socket_send_buffer_bytes;
  o.ping_interval = opt_.ping_interval;
  display::WsServer::Handlers h;
  h.on_open = [this](std::uint64_t id) { on_open(id); };
  h.on_text = [this](std::uint64_t id, std::string_view t) { on_text(id, t); };
  h.on_close = [this](std::uint64_t id) { on_close(id); };
  auto ws = display::WsServer::start(o, h);
  if (!ws) return tl::unexpected(ws.error());
  ws_ = std::move(*ws);
  return {};
}

std::string Bridge::topic_of(const std::string& device, Kind k) const {
  const std::string t(schemas_[k].topic);
  return opt_.device_id.empty() ? "/" + device + t : t;
}

Bridge::Device& Bridge::device_locked(const std::string& id) {
  auto it = devices_.find(id);
  if (it != devices_.end()) return it->second;
  Device d;
  std::vector<foxglove::Channel> added;
  for (std::size_t k = 0; k < kKinds; ++k) {
    d.channel[k] = next_channel_++;
    channels_[d.channel[k]] = {id, static_cast<Kind>(k)};
    added.push_back({d.channel[k], topic_of(id, static_cast<Kind>(k)), std::string(ch::kMessageEncoding),
                     std::string(schemas_[k].schema_name), schemas_[k].schema, std::string(ch::kSchemaEncoding)});
  }
  d.last_seen = std::chrono::steady_clock::now();
  if (ws_) {
    const auto text = foxglove::advertise(added);
    for (const auto& s : sessions_) ws_->send(s.first, text);
  }
  return devices_.emplace(id, d).first->second;
}

void Bridge::forget_silent_locked() {
  const auto now = std::chrono::steady_clock::now();
  std::vector<std::uint32_t> gone;
  for (auto it = devices_.begin(); it != devices_.end();) {
    if (now - it->second.last_seen < opt_.forget_after) {
      ++it;
      continue;
    }
    for (auto c : it->second.channel) {
      gone.push_back(c);
      channels_.erase(c);
    }
    rehab::log::notice("device %s silent for %lld s: its channels are withdrawn", it->first.c_str(),
                 static_cast<long long>(std::chrono::duration_cast<std::chrono::seconds>(opt_.forget_after).count()));
    it = devices_.erase(it);
  }
  if (gone.empty()) return;
  const auto text = foxglove::unadvertise(gone);
  for (auto& [client, s] : sessions_) {
    for (auto it = s.subs.begin(); it != s.subs.end();) {
      if (std::find(gone.begin(), gone.end(), it->second.channel) != gone.end()) {
        ws_->drop_stream(client, it->first);
        it = s.subs.erase(it);
      } else {
        ++it;
      }
    }
    ws_->send(client, text);
  }
}

template <class MakePayload>
void Bridge::publish_locked(std::uint32_t channel, bool limited, std::int64_t utc, MakePayload&& make) {
  std::string payload;
  bool made = false;
  const auto period = static_cast<std::int64_t>(std::llround(1e9 / opt_.max_rate_hz));
  for (auto& [client, s] : sessions_) {
    for (auto& [sid, sub] : s.subs) {
      if (sub.channel != channel) continue;
      if (limited) {
        // On the samples' own clock (a burst taken at once is still spread
        // over its grid); a clock that stepped back restarts the grid.
        sub.limit.offer();
        if (!sub.limit.due(utc)) {
          if (sub.limit.deadline_ns() - utc <= 2 * period) {
            ++stats_.rate_limited;
            continue;
          }
          sub.limit = display::FrameDecimator(period);
          sub.limit.offer();
          sub.limit.due(utc);
        }
      }
      if (!made) {
        payload = make();
        made = true;
      }
      if (payload.empty()) return;  // does not fit its type (never for a sample DDS delivered)
      // Queued while holding mu_: an unsubscribe (on the WebSocket thread,
      // under mu_) then posts its drop after every message of the subscription.
      ws_->stream(client, sid, foxglove::message_data(sid, ns_since_epoch(utc), payload));
      ++s.queued;
      ++stats_.messages_queued;
    }
  }
}

void Bridge::on_state(const msg::DeviceState& s, const std::string& device) {
  std::lock_guard<std::mutex> lock(mu_);
  ++stats_.states;
  Device& d = device_locked(device);
  d.last_seen = std::chrono::steady_clock::now();
  const std::int64_t t = s.timestamp().utc_ns();
  publish_locked(d.channel[kState], true, t, [&] { return cdr_.state(s); });
  publish_locked(d.channel[kTf], true, t, [&] {
    if (opt_.device_id.empty()) return ch::frame_transform(s, device + "/base", device + "/handle");
    return ch::frame_transform(s);
  });
}

void Bridge::on_event(const msg::SessionEvent& e, const std::string& device) {
  std::lock_guard<std::mutex> lock(mu_);
  ++stats_.events;
  Device& d = device_locked(device);
  d.last_seen = std::chrono::steady_clock::now();
  const std::int64_t t = e.timestamp().utc_ns();
  publish_locked(d.channel[kEvents], false, t, [&] { return cdr_.event(e); });
  publish_locked(d.channel[kLog], false, t, [&] {
    const auto line = ch::event_log(e);
    return ch::log(t, line.level, line.text, device);
  });
}

void Bridge::on_fault(const msg::FaultEvent& f, const std::string& device) {
  std::lock_guard<std::mutex> lock(mu_);
  ++stats_.faults;
  Device& d = device_locked(device);
  d.last_seen = std::chrono::steady_clock::now();
  const std::int64_t t = f.timestamp().utc_ns();
  publish_locked(d.channel[kFaults], false, t, [&] { return cdr_.fault(f); });
  publish_locked(d.channel[kLog], false, t, [&] {
    const auto line = ch::fault_log(f);
    return ch::log(t, line.level, line.text, device);
  });
}

void Bridge::dds_loop() {
  auto last_forget = std::chrono::steady_clock::now();
  while (!stop_.load()) {
    // Take even when the wait timed out: a data-available trigger that races
    // with the previous take is not raised again (as the recorder does).
    state_reader_->wait(50ms);
    std::size_t n = state_reader_->take_from_devices(
        device_of<msg::DeviceState>, [&](const msg::DeviceState& s, const auto&, const std::string& d) { on_state(s, d); });
    n += event_reader_->take_from_devices(
        device_of<msg::SessionEvent>, [&](const msg::SessionEvent& e, const auto&, const std::string& d) { on_event(e, d); });
    n += fault_reader_->take_from_devices(
        device_of<msg::FaultEvent>, [&](const msg::FaultEvent& f, const auto&, const std::string& d) { on_fault(f, d); });
    {
      std::lock_guard<std::mutex> lock(mu_);
      stats_.dropped_foreign =
          state_reader_->dropped_foreign() + event_reader_->dropped_foreign() + fault_reader_->dropped_foreign();
      const auto now = std::chrono::steady_clock::now();
      if (opt_.device_id.empty() && now - last_forget >= 1s) {
        last_forget = now;
        forget_silent_locked();
      }
    }
    // At 1 kHz per device, waking per sample costs more than forwarding it:
    // let a few milliseconds of samples gather (they keep their own times).
    if (n > 0) std::this_thread::sleep_for(5ms);
  }
}

void Bridge::on_open(std::uint64_t client) {
  std::lock_guard<std::mutex> lock(mu_);
  sessions_[client] = Session{};
  std::map<std::string, std::string> meta{{"version", opt_.version},
                                          {"devices", opt_.device_id.empty() ? "all" : opt_.device_id},
                                          {"max_rate_hz", std::to_string(opt_.max_rate_hz)}};
  ws_->send(client, foxglove::server_info("rehab-bridge", session_id_, meta));
  std::vector<foxglove::Channel> all;
  for (const auto& [id, owner] : channels_) {
    const Kind k = owner.second;
    all.push_back({id, topic_of(owner.first, k), std::string(ch::kMessageEncoding), std::string(schemas_[k].schema_name),
                   schemas_[k].schema, std::string(ch::kSchemaEncoding)});
  }
  ws_->send(client, foxglove::advertise(all));
}

void Bridge::on_close(std::uint64_t client) {
  std::lock_guard<std::mutex> lock(mu_);
  sessions_.erase(client);
}

void Bridge::on_text(std::uint64_t client, std::string_view text) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = sessions_.find(client);
  if (it == sessions_.end()) return;
  Session& s = it->second;
  auto refuse = [&](foxglove::StatusLevel level, const std::string& why) {
    ++stats_.refused_requests;
    ws_->send(client, foxglove::status(level, why));
  };
  auto req = foxglove::parse_client_message(text);
  if (!req) return refuse(foxglove::StatusLevel::kError, req.error().message);
  const auto period = static_cast<std::int64_t>(std::llround(1e9 / opt_.max_rate_hz));
  if (const auto* sub = std::get_if<foxglove::Subscribe>(&*req)) {
    for (const auto& e : sub->subscriptions) {
      if (channels_.find(e.channel_id) == channels_.end()) {
        refuse(foxglove::StatusLevel::kError, "subscribe: no channel " + std::to_string(e.channel_id));
        continue;
      }
      if (s.subs.count(e.id) != 0) {
        refuse(foxglove::StatusLevel::kError, "subscribe: subscription id " + std::to_string(e.id) + " is in use");
        continue;
      }
      const bool twice = std::any_of(s.subs.begin(), s.subs.end(),
                                     [&](const auto& kv) { return kv.second.channel == e.channel_id; });
      if (twice) {
        refuse(foxglove::StatusLevel::kError,
               "subscribe: channel " + std::to_string(e.channel_id) + " is already subscribed");
        continue;
      }
      s.subs.emplace(e.id, Sub{e.channel_id, display::FrameDecimator(period)});
    }
    return;
  }
  for (auto id : std::get<foxglove::Unsubscribe>(*req).subscription_ids) {
    if (s.subs.erase(id) == 0) {
      refuse(foxglove::StatusLevel::kWarning, "unsubscribe: no subscription " + std::to_string(id));
      continue;
    }
    ws_->drop_stream(client, id);  // what is still queued of it
  }
}

BridgeStats Bridge::stats() const {
  std::lock_guard<std::mutex> lock(mu_);
  BridgeStats st = stats_;
  if (ws_) {
    const auto w = ws_->stats();
    st.messages_sent = w.stream_sent;
    st.messages_dropped = w.stream_dropped;
  }
  st.clients = sessions_.size();
  st.devices = devices_.size();
  return st;
}

std::map<std::uint64_t, Bridge::ClientCounters> Bridge::client_counters() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::map<std::uint64_t, ClientCounters> out;
  for (const auto& [id, s] : sessions_) {
    const auto c = ws_->client_stats(id);
    out[id] = {c.stream_sent, c.stream_dropped, s.queued};
  }
  return out;
}

}  // namespace rehab::bridge
