// rehab-display: the patient display of one device (docs/patient-display.md).
//   rehab-display --device-id ulrr-01 [--port 8710] [--ws-port 8711] [--listen 127.0.0.1]
// Exit codes (device/cli/options.hpp): 0 stopped by a signal, 1 start-up failed, 64 usage,
// 70 internal error (an exception, one line on stderr).
#include <csignal>
#include <cstdio>
#include <string>

#include <pthread.h>

#include <CLI/CLI.hpp>

#include "idl/contract/ids.hpp"
#include "idl/contract/language.hpp"
#include "device/display/assets.hpp"
#include "device/display/bridge.hpp"
#include "device/cli/options.hpp"
#include "device/core/log.hpp"
#include "device/core/main_guard.hpp"
#include "device/core/version.hpp"

static int run_main(int argc, char** argv) {
  using rehab::display::Bridge;
  using rehab::display::BridgeOptions;

  CLI::App app{"rehab-display: the patient display of one RehabLink device. Serves the page on the device host "
               "and bridges it to DDS (state, session, faults, prescription in; Pause, Resume, Stop out)."};
  app.set_version_flag("--version", rehab::version::line("rehab-display"));
  rehab::cli::Style style(app, "rehab-display", rehab::log::Style::kService,
                          "  1   start-up failed (a port in use, DDS)\n");
  BridgeOptions opt;
  int ws_port = -1;
  double tolerance_mm = 15.0;
  double tolerance_deg = 8.0;
  double stale_ms = 300.0;
  style.device_id(app, opt.device_id, "device whose topics are shown (DeviceInfo.device_id)", true);
  app.add_option("--port", opt.http_port, "HTTP port of the page (0: any free port)")
      ->default_val(8710)
      ->check(CLI::Range(0, 65535));
  app.add_option("--ws-port", ws_port, "WebSocket port (default: --port + 1; 0: any free port)")
      ->check(CLI::Range(0, 65535));
  opt.bind_address = "127.0.0.1";
  style.listen(app, opt.bind_address, "address to listen on; keep the default loopback unless the screen is another host",
               {"--bind"});
  app.add_option("--frame-rate", opt.frame_rate_hz,
                 "frames per second sent to the page at most (twice the screen's rate: a frame never waits for "
                 "more than half a screen frame)")
      ->default_val(120.0)
      ->check(CLI::Range(1.0, 240.0));
  app.add_option("--target-tolerance-mm", tolerance_mm, "ULRR: distance counted as on target (mm)")
      ->default_val(15.0)
      ->check(CLI::Range(0.1, 200.0));
  app.add_option("--target-tolerance-deg", tolerance_deg, "SPINDLE: rotation error counted as on target (deg)")
      ->default_val(8.0)
      ->check(CLI::Range(0.1, 90.0));
  app.add_option("--stale-ms", stale_ms, "no device state for this long: the page shows the data as stale")
      ->default_val(300.0)
      ->check(CLI::Range(20.0, 10000.0));
  std::string language = "en";
  app.add_option("--language", language,
                 "BCP 47 tag of the page's language when the prescription names none (the patient record's "
                 "language comes with the prescription): en, es, de, it, zh-Hans, ar")
      ->default_val("en");
  opt.dds.profile = "rehab_local";
  style.dds_profile(app, opt.dds.profile);
  app.add_option("--dds-profiles-file", opt.dds.profiles_file, "DDS XML profiles file (default: see docs)");
  opt.dds.domain_id = 0;
  style.dds_domain(app, opt.dds.domain_id);
  if (auto rc = style.parse(argc, argv)) return *rc;

  if (opt.device_id.size() > rehab::contract::kDeviceIdMaxLength) {
    return style.usage_error("--device-id has more than " + std::to_string(rehab::contract::kDeviceIdMaxLength) +
                             " characters");
  }
  opt.ws_port = ws_port >= 0 ? ws_port : (opt.http_port == 0 ? 0 : opt.http_port + 1);
  if (opt.ws_port > 65535) {
    return style.usage_error("--port + 1 is not a port: give --ws-port");
  }
  if (auto problem = rehab::contract::language_tag_problem(language)) {
    return style.usage_error("--language: " + *problem);
  }
  opt.model.language = rehab::contract::canonical_language_tag(language);
  opt.model.tolerance_m = tolerance_mm * 1e-3;
  opt.model.tolerance_rad = tolerance_deg * 3.14159265358979323846 / 180.0;
  opt.model.stale_after_ns = static_cast<std::int64_t>(stale_ms * 1e6);
  opt.assets = rehab::display::embedded_assets();
  if (opt.assets.empty())
    rehab::log::warning("built without the page (node/npm missing at build time)");

  // Signals go to the main thread only (blocked before any thread starts).
  sigset_t sigs;
  sigemptyset(&sigs);
  sigaddset(&sigs, SIGINT);
  sigaddset(&sigs, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &sigs, nullptr);

  auto bridge = Bridge::start(std::move(opt));
  if (!bridge) {
    rehab::log::error("%s", bridge.error().message.c_str());
    return rehab::cli::kFailed;
  }
  // One machine-readable line for scripts and tests, then a human one.
  std::printf("{\"ready\":true,\"http_port\":%d,\"ws_port\":%d}\n", (*bridge)->http_port(), (*bridge)->ws_port());
  std::fflush(stdout);
  rehab::log::notice("page at http://127.0.0.1:%d/ (WebSocket port %d)", (*bridge)->http_port(), (*bridge)->ws_port());
  int sig = 0;
  sigwait(&sigs, &sig);
  rehab::log::notice("signal %d, stopping", sig);
  bridge->reset();
  return 0;
}

int main(int argc, char** argv) {
  return rehab::guarded_main("rehab-display", [&] { return run_main(argc, argv); });
}
