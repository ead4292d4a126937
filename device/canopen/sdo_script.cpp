#include "device/canopen/sdo_script.hpp"

#include <cstdio>

#include "device/canopen/sdo_abort.hpp"
#include "device/canopen/sdo_client.hpp"

namespace rehab::canopen {

std::string describe(const SdoWrite& w) {
  char b[48];
  std::snprintf(b, sizeof b, "0x%04X:%02X", w.index, w.sub);
  std::string s = b;
  if (w.what != nullptr && *w.what != '\0') s += std::string(" (") + w.what + ")";
  return s;
}

Status run_script(SdoClient& sdo, const SdoScript& script) {
  for (const SdoWrite& w : script) {
    const auto b = w.bytes();
    auto ok = sdo.download(w.index, w.sub, std::span<const std::uint8_t>(b.data(), w.size));
    if (!ok && !(w.optional && ok.error().code == SdoAbort::no_object)) {
      return error(ok.error().code, describe(w) + ": " + ok.error().message);
    }
  }
  return {};
}

void SdoScriptRunner::start(const SdoScript& script) noexcept {
  script_ = &script;
  next_ = 0;
  in_flight_ = false;
  result_ = {};
  failed_at_ = 0;
}

void SdoScriptRunner::cancel() noexcept {
  script_ = nullptr;
  in_flight_ = false;
}

bool SdoScriptRunner::step(SdoClient& sdo, std::int64_t now_ns) noexcept {
  if (script_ == nullptr) return false;
  if (in_flight_) {
    if (sdo.busy()) return true;  // the response (or the client's timeout) comes with a later Master::read
    in_flight_ = false;
    const std::error_code ec = sdo.result();
    const SdoWrite& w = (*script_)[next_];
    if (ec && !(w.optional && ec == SdoAbort::no_object)) {
      result_ = ec;
      failed_at_ = next_;
      script_ = nullptr;
      return false;
    }
    ++next_;
  }
  if (next_ >= script_->size()) {
    script_ = nullptr;
    return false;
  }
  const SdoWrite& w = (*script_)[next_];
  buf_ = w.bytes();
  if (auto ec = sdo.start_download(w.index, w.sub, std::span<const std::uint8_t>(buf_.data(), w.size), now_ns)) {
    if (ec == SdoAbort::no_resource) return true;  // the client is busy with something else: next cycle
    result_ = ec;
    failed_at_ = next_;
    script_ = nullptr;
    return false;
  }
  in_flight_ = true;
  return true;
}

}  // namespace rehab::canopen
