// rehab-fake-device ID spindle|ulrr [reject-word]: a fake device process for
// the browser test. Rejects prescriptions whose notes contain reject-word.
// Runs until SIGTERM/SIGINT.
#include <csignal>
#include <cstdio>
#include <string>

#include "tests/clinic/dds/fake_device.hpp"

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: rehab-fake-device ID spindle|ulrr [reject-word]\n");
    return 2;
  }
  const std::string model = argv[2];
  if (model != "spindle" && model != "ulrr") {
    std::fprintf(stderr, "rehab-fake-device: model must be spindle or ulrr\n");
    return 2;
  }
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  const std::string word = argc > 3 ? argv[3] : "";
  rehab::clinic::testing::FakeDevice::Policy policy;
  if (!word.empty())
    policy = [word](const rehab::msg::Prescription& p) -> std::optional<std::string> {
      if (p.notes().to_string().find(word) != std::string::npos) return "notes ask for a rejection";
      return std::nullopt;
    };
  auto d = rehab::clinic::testing::FakeDevice::start(
      argv[1], model == "ulrr" ? rehab::msg::DEVICE_MODEL_ULRR : rehab::msg::DEVICE_MODEL_SPINDLE, policy);
  if (!d) {
    std::fprintf(stderr, "rehab-fake-device: %s\n", d.error().message.c_str());
    return 1;
  }
  std::printf("rehab-fake-device %s ready\n", argv[1]);
  std::fflush(stdout);
  int sig = 0;
  sigwait(&set, &sig);
  return 0;
}
