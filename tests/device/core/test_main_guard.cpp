// guarded_main: an exception out of a program's body is one line on stderr
// and an exit code, not an abort.
#include "device/core/main_guard.hpp"

#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

namespace rehab {
namespace {

TEST(MainGuard, AnEscapingExceptionIsOneLineAndTheExitCode) {
  ::testing::internal::CaptureStderr();
  const int rc = guarded_main("rehab-test", []() -> int { throw std::runtime_error("bad\nthing\x1b[2J"); });
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(rc, kInternalErrorExit);
  EXPECT_EQ(err, "rehab-test: internal error: bad thing [2J\n");

  ::testing::internal::CaptureStderr();
  EXPECT_EQ(guarded_main("rehab-test", []() -> int { throw 42; }, 3), 3);
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "rehab-test: internal error: unknown exception\n");

  EXPECT_EQ(guarded_main("rehab-test", [] { return 5; }), 5);  // a normal return passes through
}

}  // namespace
}  // namespace rehab
