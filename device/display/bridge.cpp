#include "device/display/bridge.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include "device/core/log.hpp"
#include "idl/contract/ids.hpp"
#include "device/core/clock.hpp"
#include "device/display/names.hpp"
#include "device/websocket/ws_server.hpp"
#include "device/http/boundary.hpp"
#include "device/http/bounded_server.hpp"

namespace rehab::display {

using nlohmann::json;

namespace {

void log_line(const std::string& s) { rehab::log::info("%s", s.c_str()); }

json summary_json(const LatencySummary& s) {
  return json{{"count", s.count}, {"window", s.window}, {"p50_ms", s.p50_ms}, {"p90_ms", s.p90_ms},
              {"p99_ms", s.p99_ms}, {"max_ms", s.max_ms}, {"mean_ms", s.mean_ms}};
}

bool is_wildcard(const std::string& addr) { return addr == "0.0.0.0" || addr == "::"; }

std::string host_port(const std::string& host, int port) {
  const bool v6 = host.find(':') != std::string::npos;
  return (v6 ? "[" + host + "]" : host) + ":" + std::to_string(port);
}

// {"ok": false, "error": message} with `status`; never throws (the last
// resort is the status alone), whatever bytes the message quotes.
void set_error(httplib::Response& res, int status, const std::string& message) noexcept {
  try {
    res.status = status;
    res.set_content(http::json_text(json{{"ok", false}, {"error", message}}), "application/json");
  } catch (...) {
    res.status = status;
    res.body.clear();
  }
}

}  // namespace

Bridge::Bridge(BridgeOptions opt) : opt_(std::move(opt)), model_([this] {
  ModelOptions m = opt_.model;
  m.device_id = opt_.device_id;
  return m;
}()) {
  // Start above any sequence an earlier run used: milliseconds since the epoch.
  command_sequence_ = static_cast<std::uint64_t>(utc_ns() / 1'000'000);
}

Result<std::unique_ptr<Bridge>> Bridge::start(BridgeOptions opt) {
  if (!contract::id_length_ok(opt.device_id, contract::kDeviceIdMaxLength))
    return error("device id must have 1.." + std::to_string(contract::kDeviceIdMaxLength) + " characters, got \"" +
                 opt.device_id + "\"");
  if (!(opt.frame_rate_hz >= 1.0 && opt.frame_rate_hz <= 240.0))
    return error("frame rate must lie in 1..240 Hz, got " + std::to_string(opt.frame_rate_hz));
  std::unique_ptr<Bridge> b(new Bridge(std::move(opt)));
  if (auto ok = b->setup_dds(); !ok) return tl::unexpected(ok.error());
  if (auto ok = b->setup_ws(); !ok) return tl::unexpected(ok.error());
  if (auto ok = b->setup_http(); !ok) return tl::unexpected(ok.error());
  b->dds_thread_ = std::thread([p = b.get()] { p->dds_loop(); });
  return b;
}

Bridge::~Bridge() {
  stop_ = true;
  if (dds_thread_.joinable()) dds_thread_.join();
  if (http_) http_->stop();
  if (http_thread_.joinable()) http_thread_.join();
  ws_.reset();
}

int Bridge::ws_port() const { return ws_ ? ws_->port() : 0; }

Status Bridge::setup_dds() {
  auto opts = opt_.dds;
  if (opts.name.empty()) opts.name = "rehab-display/" + opt_.device_id;
  auto p = dds::Participant::create(opts);
  if (!p) return tl::unexpected(p.error());
  participant_ = std::move(*p);
  auto fail = [](const Error& e) { return tl::unexpected<Error>(e); };
  if (auto ok = dds::partition::check_device_id(opt_.device_id); !ok) return fail(ok.error());
  // Permissions model (docs/deployment.md section 2, role display): the
  // display sees and commands only its own device, partition "device/<id>",
  // in every profile.
  const dds::EndpointOptions own{.partitions = {dds::partition::device(opt_.device_id)}};
  auto sr = participant_->reader<msg::DeviceStatePubSubType>(dds::topic::kDeviceState, "device_state", own);
  if (!sr) return fail(sr.error());
  state_reader_ = std::move(*sr);
  auto ir = participant_->reader<msg::DeviceInfoPubSubType>(dds::topic::kDeviceInfo, "device_info", own);
  if (!ir) return fail(ir.error());
  info_reader_ = std::move(*ir);
  auto er = participant_->reader<msg::SessionEventPubSubType>(dds::topic::kSessionEvent, "session_event", own);
  if (!er) return fail(er.error());
  session_reader_ = std::move(*er);
  auto fr = participant_->reader<msg::FaultEventPubSubType>(dds::topic::kFault, "fault", own);
  if (!fr) return fail(fr.error());
  fault_reader_ = std::move(*fr);
  auto pr = participant_->reader<msg::PrescriptionPubSubType>(dds::topic::kPrescription, "prescription", own);
  if (!pr) return fail(pr.error());
  prescription_reader_ = std::move(*pr);
  auto cw = participant_->writer<msg::ExerciseCommandPubSubType>(dds::topic::kCommand, "command", own);
  if (!cw) return fail(cw.error());
  command_writer_ = std::move(*cw);
  return {};
}

bool Bridge::host_allowed(const std::string& host, int port) const {
  if (is_wildcard(opt_.bind_address)) return true;  // exposed on purpose: names unknown
  for (const char* h : {"127.0.0.1", "localhost", "::1"})
    if (host == host_port(h, port)) return true;
  return host == host_port(opt_.bind_address, port);
}

bool Bridge::origin_allowed(const std::string& origin) const {
  if (origin.empty()) return true;  // not a browser page
  if (is_wildcard(opt_.bind_address)) return true;
  const std::string prefix = "http://";
  if (origin.rfind(prefix, 0) != 0) return false;
  return host_allowed(origin.substr(prefix.size()), http_port_);
}

Status Bridge::setup_ws() {
  WsServer::Options o;
  o.bind_address = opt_.bind_address;
  o.port = opt_.ws_port;
  WsServer::Handlers h;
  h.on_open = [this](std::uint64_t id) { on_open(id); };
  h.on_text = [this](std::uint64_t id, std::string_view t) { on_text(id, t); };
  o.admit = [this](const std::string& host, const std::string& origin, int port) -> std::string {
    if (!host_allowed(host, port)) return "Host not allowed: " + host;
    if (!origin_allowed(origin)) return "Origin not allowed: " + origin;
    return {};
  };
  auto ws = WsServer::start(o, h);
  if (!ws) return tl::unexpected(ws.error());
  ws_ = std::move(*ws);
  return {};
}

Status Bridge::setup_http() {
  // A kiosk has one page open; the rest of the connections are for tools and
  // tests. Idle or slowly sending clients cannot hold the page's threads
  // (http::BoundedServer: deadlines per request, more than 32 answered 503).
  http::ServerLimits limits;
  limits.max_connections = 32;
  limits.max_request_bytes = 64 * 1024;  // commands and latency resets are a few bytes
  auto server = std::make_unique<http::BoundedServer>(limits);
  server->set_busy_response("application/json", R"({"ok":false,"error":"too many connections: try again"})");
  const int bound = server->bind(opt_.bind_address, opt_.http_port);
  if (bound <= 0)
    return error("cannot bind the HTTP server to " + host_port(opt_.bind_address, opt_.http_port) +
                 (opt_.http_port == 0 ? "" : " (port in use?)"));
  http_port_ = bound;
  http_ = std::move(server);

  std::string connect = "'self'";
  for (const char* h : {"127.0.0.1", "localhost"}) connect += " ws://" + host_port(h, ws_->port());
  if (!is_wildcard(opt_.bind_address)) connect += " ws://" + host_port(opt_.bind_address, ws_->port());
  else connect += " ws:";
  http_->set_default_headers({
      {"Content-Security-Policy", "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
                                  "connect-src " + connect + "; base-uri 'none'; form-action 'none'; "
                                  "frame-ancestors 'none'"},
      {"X-Content-Type-Options", "nosniff"},
      {"Referrer-Policy", "no-referrer"},
      {"Cache-Control", "no-cache"},
  });

  http_->set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
    if (!host_allowed(req.get_header_value("Host"), http_port_)) {
      set_error(res, 403, "Host not allowed");
      return httplib::Server::HandlerResponse::Handled;
    }
    if (req.method == "POST" && !origin_allowed(req.get_header_value("Origin"))) {
      set_error(res, 403, "Origin not allowed");
      return httplib::Server::HandlerResponse::Handled;
    }
    return httplib::Server::HandlerResponse::Unhandled;
  });

  if (opt_.assets.empty()) {
    http_->Get("/", [](const httplib::Request&, httplib::Response& res) {
      res.status = 503;
      res.set_content(
          "rehab-display was built without its page (node/npm were missing at build time): rebuild with them.\n",
          "text/plain; charset=utf-8");
    });
  }
  for (const auto& a : opt_.assets) {
    const Asset asset = a;
    http_->Get(std::string(asset.path), [asset](const httplib::Request&, httplib::Response& res) {
      res.set_content(asset.data.data(), asset.data.size(), std::string(asset.content_type).c_str());
    });
  }
  http_->Get("/favicon.ico", [](const httplib::Request&, httplib::Response& res) { res.status = 204; });
  http_->Get("/api/config", [this](const httplib::Request&, httplib::Response& res) {
    res.set_content(config_json(), "application/json");
  });
  http_->Get("/api/status", [this](const httplib::Request&, httplib::Response& res) {
    res.set_content(status_json(), "application/json");
  });
  http_->Get("/api/latency", [this](const httplib::Request&, httplib::Response& res) {
    res.set_content(latency_json(), "application/json");
  });
  http_->Post("/api/latency/reset", [this](const httplib::Request&, httplib::Response& res) {
    reset_latency();
    res.set_content("{\"ok\":true}", "application/json");
  });
  http_->Post("/api/command", [this](const httplib::Request& req, httplib::Response& res) {
    // JSON only: a cross-site form cannot send it without a CORS preflight,
    // which is never granted; nor can a look-alike (application/json-patch+json).
    if (!http::is_json_media_type(req.get_header_value("Content-Type"))) {
      set_error(res, 415, "Content-Type must be application/json (optionally ; charset=utf-8)");
      return;
    }
    const json j = json::parse(req.body, nullptr, false);
    std::optional<Action> a;
    if (j.is_object() && j.contains("action") && j["action"].is_string()) a = parse_action(j["action"].get<std::string>());
    if (!a) {
      res.status = 400;
      res.set_content(ack_json(0, std::nullopt, 0, false, "body must be {\"action\":\"pause\"|\"resume\"|\"stop\"}"),
                      "application/json");
      return;
    }
    const std::int64_t id = j.contains("id") && j["id"].is_number_integer() ? j["id"].get<std::int64_t>() : 0;
    res.set_content(press(*a, id), "application/json");
  });

  // Neither may throw: they run outside cpp-httplib's catch of the routing.
  http_->set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr) {
    set_error(res, 500, "internal error while handling the request");
  });
  http_->set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;
    const int status = res.status;
    set_error(res, status,
              status == 404 ? "no such page: " + req.method + " " + req.path
                            : "the request was refused (HTTP " + std::to_string(status) + ")");
  });

  http_thread_ = std::thread([this] { http_->listen_after_bind(); });
  return {};
}

std::string Bridge::config_json() const {
  return http::json_text(json{{"device_id", opt_.device_id},
                              {"ws_port", ws_port()},
                              {"ws_path", "/ws"},
                              {"frame_rate_hz", opt_.frame_rate_hz},
                              {"language", opt_.model.language},
                              {"version", opt_.version}});
}

std::string Bridge::press(Action a, std::int64_t client_id) {
  std::string session;
  {
    std::lock_guard<std::mutex> lock(model_mutex_);
    session = model_.session_id();
  }
  std::lock_guard<std::mutex> lock(command_mutex_);
  const std::uint64_t seq = ++command_sequence_;
  const auto cmd = make_command(command_kind(a), opt_.device_id, seq, session, utc_ns(), mono_ns());
  const int readers = command_writer_->matched();
  const bool ok = command_writer_->write(cmd);
  log_line(std::string("button ") + std::string(to_string(a)) + " -> " + std::string(name(command_kind(a))) +
           " #" + std::to_string(seq) + (ok ? "" : " (write refused)") + ", " + std::to_string(readers) +
           " command reader(s) matched");
  if (!ok) return ack_json(client_id, a, seq, false, "the command could not be published");
  auto j = json::parse(ack_json(client_id, a, seq, true));
  // No reader: nobody (no device) heard it. The page says so.
  j["readers"] = readers;
  return http::json_text(j);
}

void Bridge::on_open(std::uint64_t client) {
  std::string hello, frame;
  {
    std::lock_guard<std::mutex> lock(model_mutex_);
    hello = model_.hello_json();
    frame = encode_frame(model_.frame(mono_ns(), utc_ns()));
  }
  ws_->send(client, std::move(hello));
  ws_->send(client, std::move(frame));
}

void Bridge::on_text(std::uint64_t client, std::string_view text) {
  auto m = parse_client_message(text);
  if (!m) {
    log_line("bad message from the page: " + m.error());
    ws_->send(client, http::json_text(json{{"t", "error"}, {"error", m.error()}}));
    return;
  }
  if (const auto* c = std::get_if<CommandRequest>(&*m)) {
    ws_->send(client, press(c->action, c->id));
    return;
  }
  const auto& r = std::get<LatencyReport>(*m);
  std::lock_guard<std::mutex> lock(latency_mutex_);
  for (double v : r.frame_ms) page_latency_.add(v);
  for (double v : r.render_ms) render_time_.add(v);
}

void Bridge::dds_loop() {
  FrameDecimator dec(static_cast<std::int64_t>(1e9 / opt_.frame_rate_hz));
  std::uint64_t hello_rev = 0;
  std::int64_t last_publish = 0;
  std::int64_t last_alive_check = 0;
  std::uint64_t last_seq_sent = 0;
  while (!stop_) {
    std::int64_t now = mono_ns();
    std::int64_t wait_ns = 20'000'000;  // other topics are polled at least every 20 ms
    if (dec.pending()) wait_ns = std::clamp<std::int64_t>(dec.deadline_ns() - now, 0, wait_ns);
    wait_ns = std::min<std::int64_t>(wait_ns, std::max<std::int64_t>(0, last_publish + opt_.keepalive_ns - now));
    if (wait_ns > 0) state_reader_->wait(std::chrono::nanoseconds(wait_ns));

    now = mono_ns();
    bool new_state = false;
    std::string hello;
    std::vector<std::string> events;
    {
      std::lock_guard<std::mutex> lock(model_mutex_);
      state_reader_->take([&](const msg::DeviceState& s, const auto&) { new_state |= model_.on_state(s, now); });
      info_reader_->take([&](const msg::DeviceInfo& s, const auto&) { model_.on_info(s); });
      prescription_reader_->take([&](const msg::Prescription& s, const auto&) { model_.on_prescription(s); });
      session_reader_->take([&](const msg::SessionEvent& s, const auto&) { model_.on_session_event(s); });
      fault_reader_->take([&](const msg::FaultEvent& s, const auto&) { model_.on_fault(s); });
      if (now - last_alive_check > 100'000'000) {
        last_alive_check = now;
        // Liveliness of the state writers (the device's 1 s lease).
        if (model_.have_state()) model_.on_device_alive(state_reader_->alive_writers() > 0);
      }
      if (model_.hello_revision() != hello_rev) {
        hello_rev = model_.hello_revision();
        hello = model_.hello_json();
        last_hello_ = hello;
      }
      events = model_.take_events();
    }
    if (!hello.empty()) ws_->broadcast(std::move(hello));
    for (auto& e : events) ws_->broadcast(std::move(e));
    if (new_state) dec.offer();

    const bool keepalive = now - last_publish >= opt_.keepalive_ns;
    if (dec.due(now) || keepalive) {
      Frame f;
      {
        std::lock_guard<std::mutex> lock(model_mutex_);
        f = model_.frame(now, utc_ns());
      }
      std::string text = encode_frame(f);
      {
        std::lock_guard<std::mutex> lock(model_mutex_);
        last_frame_ = text;
      }
      ws_->publish_latest(std::move(text));
      last_publish = now;
      ++frames_published_;
      if (f.have_state && f.sequence != last_seq_sent) {
        last_seq_sent = f.sequence;
        std::lock_guard<std::mutex> lock(latency_mutex_);
        bridge_latency_.add(f.age_ms);
      }
    }
  }
}

std::string Bridge::latency_json() const {
  std::lock_guard<std::mutex> lock(latency_mutex_);
  return json{{"page_frame", summary_json(page_latency_.summary())},
              {"page_render", summary_json(render_time_.summary())},
              {"bridge", summary_json(bridge_latency_.summary())},
              {"definition",
               "page_frame: DeviceState.timestamp to the start of the browser frame after the one that drew it; "
               "bridge: DeviceState.timestamp to the WebSocket publish"}}
      .dump();
}

void Bridge::reset_latency() {
  std::lock_guard<std::mutex> lock(latency_mutex_);
  page_latency_.reset();
  render_time_.reset();
  bridge_latency_.reset();
}

std::string Bridge::status_json() const {
  json j;
  {
    std::lock_guard<std::mutex> lock(model_mutex_);
    j["hello"] = last_hello_.empty() ? json(nullptr) : json::parse(last_hello_, nullptr, false);
    j["frame"] = last_frame_.empty() ? json(nullptr) : json::parse(last_frame_, nullptr, false);
    j["states_received"] = model_.states_received();
    j["states_lost"] = model_.states_lost();
  }
  const auto s = ws_->stats();
  j["websocket"] = json{{"clients", ws_->clients()},          {"accepted", s.accepted},
                        {"refused", s.refused},               {"frames_sent", s.frames_sent},
                        {"frames_replaced", s.frames_replaced}, {"dropped_slow", s.dropped_slow},
                        {"protocol_errors", s.protocol_errors}};
  j["frames_published"] = frames_published_.load();
  j["command_readers"] = command_writer_->matched();
  return http::json_text(j);
}

}  // namespace rehab::display
