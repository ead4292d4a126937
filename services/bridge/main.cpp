// rehab-bridge: live device data for Foxglove (clinic/bridge/README.md).
//   rehab-bridge [--device-id ID] [--port 8765] [--listen 127.0.0.1] [--max-rate-hz 100] ...
// Exit codes (device/cli/options.hpp): 0 stopped by a signal, 1 start-up failed (port in
// use, DDS), 64 bad option, 70 internal error (an exception, one line on stderr).
#include <arpa/inet.h>

#include <csignal>
#include <cstdio>
#include <string>

#include <pthread.h>

#include <CLI/CLI.hpp>

#include "device/cli/options.hpp"
#include "device/core/log.hpp"
#include "device/core/main_guard.hpp"
#include "clinic/bridge/bridge.hpp"
#include "device/core/version.hpp"
#include "device/http/boundary.hpp"

namespace {

bool numeric_address(const std::string& a) {
  unsigned char buf[16];
  return inet_pton(AF_INET, a.c_str(), buf) == 1 || inet_pton(AF_INET6, a.c_str(), buf) == 1;
}

// "https://app.foxglove.dev", "http://localhost:8080": a scheme, "://" and a
// host, nothing else (an Origin header is exactly that).
std::string check_origin(const std::string& o) {
  const auto sep = o.find("://");
  if (sep == std::string::npos || sep == 0) return "\"" + o + "\" is not an origin (scheme://host[:port])";
  const auto scheme = o.substr(0, sep);
  if (scheme != "http" && scheme != "https") return "\"" + o + "\": the scheme must be http or https";
  const auto rest = o.substr(sep + 3);
  if (rest.empty() || rest.find('/') != std::string::npos) return "\"" + o + "\": no path allowed, only scheme://host[:port]";
  if (auto why = rehab::http::check_host_name(rest); !why.empty()) return "\"" + o + "\": " + why;
  return {};
}

}  // namespace

static int run_main(int argc, char** argv) {
  using rehab::bridge::Bridge;
  using rehab::bridge::BridgeOptions;

  CLI::App app{"rehab-bridge: live RehabLink device data for Foxglove (WebSocket protocol foxglove.websocket.v1, "
               "read-only). Channels /state, /events, /faults (CDR, omgidl schemas), /tf and /log, as the MCAP export."};
  app.set_version_flag("--version", rehab::version::line("rehab-bridge"));
  rehab::cli::Style style(app, "rehab-bridge", rehab::log::Style::kService,
                          "  1   start-up failed (the port in use, DDS)\n");
  BridgeOptions opt;
  int max_queue = 1024;
  int max_clients = 16;
  int forget_s = 30;
  style.device_id(app, opt.device_id,
                  "the device to bridge (topics /state, ...); without it every device seen (topics /<id>/state, ...)",
                  false);
  app.add_option("--port", opt.port, "WebSocket port (0: any free port)")->check(CLI::Range(0, 65535))->capture_default_str();
  style.listen(app, opt.bind_address,
               "numeric address to listen on; keep the loopback default unless Foxglove runs on another host",
               {"--bind"});
  app.add_option("--allowed-host", opt.allowed_hosts,
                 "a Host header value to accept besides the listen address (and localhost/127.0.0.1/[::1] when it is "
                 "loopback or a wildcard): NAME or NAME:PORT; repeatable");
  app.add_option("--allowed-origin", opt.allowed_origins,
                 "a browser page origin allowed to connect, e.g. https://app.foxglove.dev; repeatable. Without it only "
                 "clients that send no Origin (Foxglove desktop, scripts) connect");
  app.add_option("--max-rate-hz", opt.max_rate_hz, "/state and /tf messages per second per subscription, at most")
      ->check(CLI::Range(1.0, 1000.0))
      ->capture_default_str();
  app.add_option("--max-queue", max_queue,
                 "messages queued per client; when full the oldest is dropped (counted), so a slow client only "
                 "loses its own")
      ->check(CLI::Range(16, 65536))
      ->capture_default_str();
  app.add_option("--max-clients", max_clients, "clients connected at once")->check(CLI::Range(1, 256))->capture_default_str();
  app.add_option("--forget-after-s", forget_s,
                 "without --device-id: a device silent this long has its channels withdrawn (unadvertise)")
      ->check(CLI::Range(1, 86400))
      ->capture_default_str();
  style.dds_profile(app, opt.dds.profile);
  app.add_option("--dds-profiles-file", opt.dds.profiles_file, "DDS XML profiles file (default: see docs)");
  style.dds_domain(app, opt.dds.domain_id);
  if (auto rc = style.parse(argc, argv)) return *rc;
  auto usage = [&style](const std::string& what) { return style.usage_error(what); };
  if (!opt.device_id.empty())
    if (auto ok = rehab::dds::partition::check_device_id(opt.device_id); !ok)
      return usage("--device-id: " + ok.error().message);
  if (!numeric_address(opt.bind_address))
    return usage("--listen: \"" + opt.bind_address + "\" is not a numeric IPv4 or IPv6 address");
  for (const auto& h : opt.allowed_hosts)
    if (auto why = rehab::http::check_host_name(h); !why.empty()) return usage("--allowed-host " + why);
  for (const auto& o : opt.allowed_origins)
    if (auto why = check_origin(o); !why.empty()) return usage("--allowed-origin " + why);
  opt.max_queue_messages = static_cast<std::size_t>(max_queue);
  opt.max_clients = static_cast<std::size_t>(max_clients);
  opt.forget_after = std::chrono::seconds(forget_s);

  // Signals go to the main thread only (blocked before any thread starts).
  sigset_t sigs;
  sigemptyset(&sigs);
  sigaddset(&sigs, SIGINT);
  sigaddset(&sigs, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &sigs, nullptr);

  const std::string bind = opt.bind_address;
  auto bridge = Bridge::start(std::move(opt));
  if (!bridge) {
    rehab::log::error("%s", bridge.error().message.c_str());
    return rehab::cli::kFailed;
  }
  // One machine-readable line for scripts and tests, then a human one.
  std::printf("{\"ready\":true,\"port\":%d}\n", (*bridge)->port());
  std::fflush(stdout);
  rehab::log::notice("Foxglove WebSocket at ws://%s:%d/",
               bind.find(':') != std::string::npos ? ("[" + bind + "]").c_str() : bind.c_str(), (*bridge)->port());
  int sig = 0;
  sigwait(&sigs, &sig);
  const auto st = (*bridge)->stats();
  rehab::log::notice(
               "signal %d, stopping (state %llu, events %llu, faults %llu taken; %llu messages sent, "
               "%llu dropped from full client queues)",
               sig, static_cast<unsigned long long>(st.states), static_cast<unsigned long long>(st.events),
               static_cast<unsigned long long>(st.faults), static_cast<unsigned long long>(st.messages_sent),
               static_cast<unsigned long long>(st.messages_dropped));
  bridge->reset();
  return 0;
}

int main(int argc, char** argv) {
  return rehab::guarded_main("rehab-bridge", [&] { return run_main(argc, argv); });
}
