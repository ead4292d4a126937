// The shared command-line style (device/cli/options.hpp) and the log
// (device/core/log.hpp): names, deprecated spellings, exit codes, journald
// priorities and timestamps.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <algorithm>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "device/cli/options.hpp"
#include "device/core/log.hpp"
#include "tests/support/temp_dir.hpp"

namespace {

using rehab::log::Level;
using rehab::log::Style;

// Runs `body` with stderr redirected to a file; returns what it wrote.
template <class Body>
std::string capture_stderr(Body&& body) {
  rehab::testing::TempDir dir("cli-style");
  const std::string path = dir.file("stderr.txt");
  std::fflush(stderr);
  const int saved = ::dup(STDERR_FILENO);
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  ::dup2(fd, STDERR_FILENO);
  ::close(fd);
  body();
  std::fflush(stderr);
  ::dup2(saved, STDERR_FILENO);
  ::close(saved);
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::optional<int> parse(rehab::cli::Style& style, std::vector<const char*> args) {
  args.insert(args.begin(), "rehab-test");
  return style.parse(static_cast<int>(args.size()), args.data());
}

TEST(Log, JournalLinesCarryThePriorityAndNoTimestamp) {
  EXPECT_EQ(rehab::log::format_line(Level::kWarning, "disk full", true, Style::kService, "rehab-recorder", 0),
            "<4>rehab-recorder: warning: disk full\n");
  EXPECT_EQ(rehab::log::format_line(Level::kError, "x", true, Style::kTool, "rehab-review", 0),
            "<3>rehab-review: error: x\n");
  EXPECT_EQ(rehab::log::format_line(Level::kInfo, "up", true, Style::kService, "rehab-device", 0),
            "<6>rehab-device: up\n");
  EXPECT_EQ(rehab::log::format_line(Level::kDebug, "d", true, Style::kService, "rehab-device", 0),
            "<7>rehab-device: debug: d\n");
}

TEST(Log, TerminalLinesOfServicesAreStampedToolsAreNot) {
  // 2026-12-24T07:31:02.518Z
  EXPECT_EQ(rehab::log::format_line(Level::kNotice, "ready", false, Style::kService, "rehab-clinic", 1798097462518LL),
            "2026-12-24T07:31:02.518Z rehab-clinic: ready\n");
  EXPECT_EQ(rehab::log::format_line(Level::kError, "no session s-1", false, Style::kTool, "rehab-review", 1), 
            "rehab-review: error: no session s-1\n");
}

TEST(Log, OneMessageIsOneLine) {
  EXPECT_EQ(rehab::log::format_line(Level::kError, "a\nb\tc\n", true, Style::kTool, "t", 0), "<3>t: error: a b c\n");
}

TEST(Log, JournalStreamMustNameStderrsFile) {
  rehab::testing::TempDir dir("cli-journal");
  const std::string path = dir.file("j");
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT, 0600);
  ASSERT_GE(fd, 0);
  struct stat st {};
  ASSERT_EQ(::fstat(fd, &st), 0);
  const std::string mine = std::to_string(st.st_dev) + ":" + std::to_string(st.st_ino);
  ::setenv("JOURNAL_STREAM", mine.c_str(), 1);
  EXPECT_TRUE(rehab::log::journal_stream_is(fd));
  ::setenv("JOURNAL_STREAM", (std::to_string(st.st_dev) + ":" + std::to_string(st.st_ino + 1)).c_str(), 1);
  EXPECT_FALSE(rehab::log::journal_stream_is(fd)) << "a stream inherited by a child that redirected stderr";
  ::setenv("JOURNAL_STREAM", "garbage", 1);
  EXPECT_FALSE(rehab::log::journal_stream_is(fd));
  ::unsetenv("JOURNAL_STREAM");
  EXPECT_FALSE(rehab::log::journal_stream_is(fd));
  ::close(fd);
}

TEST(Log, ThresholdDropsLessSevereLines) {
  rehab::log::init("rehab-test", Style::kTool);
  rehab::log::set_threshold(Level::kWarning);
  const std::string err = capture_stderr([] {
    rehab::log::info("hidden");
    rehab::log::warning("shown %d", 1);
  });
  rehab::log::set_threshold(Level::kInfo);
  EXPECT_EQ(err, "rehab-test: warning: shown 1\n");
  EXPECT_EQ(rehab::log::parse_level("debug"), Level::kDebug);
  EXPECT_FALSE(rehab::log::parse_level("verbose"));
}

struct Tool {
  CLI::App app{"rehab-test"};
  rehab::cli::Style style{app, "rehab-test", Style::kTool, "  2   not found\n"};
  int domain = 0;
  std::string profile = "rehab_local", id, model, listen = "127.0.0.1", db;
  bool json = false;
  Tool() {
    style.dds_domain(app, domain, {"--domain"});
    style.dds_profile(app, profile, {"--profile"});
    style.device_id(app, id, "device", true, {"--id"});
    style.model(app, model, false, {"--device"});
    style.listen(app, listen, "address", {"--bind", "--host"});
    style.db(app, db, "database");
    style.json(app, json);
  }
};

TEST(CliStyle, SharedNamesParse) {
  Tool t;
  EXPECT_FALSE(parse(t.style, {"--dds-domain", "7", "--dds-profile", "p", "--device-id", "d1", "--model", "ulrr",
                               "--listen", "0.0.0.0", "--db", "x.db", "--json", "--log-level", "warning"}));
  EXPECT_EQ(t.domain, 7);
  EXPECT_EQ(t.profile, "p");
  EXPECT_EQ(t.id, "d1");
  EXPECT_EQ(t.model, "ulrr");
  EXPECT_EQ(t.listen, "0.0.0.0");
  EXPECT_EQ(t.db, "x.db");
  EXPECT_TRUE(t.json);
  EXPECT_EQ(rehab::log::threshold(), Level::kWarning);
  rehab::log::set_threshold(Level::kInfo);
}

// The units' env files set REHAB_DDS_PROFILE / REHAB_DDS_DOMAIN: they are the
// defaults, the command line overrides them, a malformed domain is a usage error.
TEST(CliStyle, TheDdsOptionsDefaultToTheDeploymentsEnvironment) {
  ::setenv("REHAB_DDS_PROFILE", "rehab_wan_secure", 1);
  ::setenv("REHAB_DDS_DOMAIN", "12", 1);
  {
    Tool t;
    EXPECT_FALSE(parse(t.style, {"--device-id", "d1"}));
    EXPECT_EQ(t.profile, "rehab_wan_secure");
    EXPECT_EQ(t.domain, 12);
  }
  {
    Tool t;
    EXPECT_FALSE(parse(t.style, {"--device-id", "d1", "--dds-profile", "p", "--dds-domain", "3"}));
    EXPECT_EQ(t.profile, "p");
    EXPECT_EQ(t.domain, 3);
  }
  ::setenv("REHAB_DDS_DOMAIN", "12x", 1);
  {
    Tool t;
    std::optional<int> rc;
    const std::string err = capture_stderr([&] { rc = parse(t.style, {"--device-id", "d1"}); });
    EXPECT_EQ(rc, 64);
    EXPECT_NE(err.find("REHAB_DDS_DOMAIN=12x"), std::string::npos) << err;
  }
  ::unsetenv("REHAB_DDS_PROFILE");
  ::unsetenv("REHAB_DDS_DOMAIN");
  Tool t;
  EXPECT_FALSE(parse(t.style, {"--device-id", "d1"}));
  EXPECT_EQ(t.profile, "rehab_local");
  EXPECT_EQ(t.domain, 0);
}

TEST(CliStyle, DeprecatedSpellingsWorkAndWarnOnce) {
  Tool t;
  std::optional<int> rc;
  const std::string err = capture_stderr(
      [&] { rc = parse(t.style, {"--domain", "3", "--id", "d2", "--device", "spindle", "--bind", "::1"}); });
  EXPECT_FALSE(rc);
  EXPECT_EQ(t.domain, 3);
  EXPECT_EQ(t.id, "d2") << "a required option given by its old name is given";
  EXPECT_EQ(t.model, "spindle");
  EXPECT_EQ(t.listen, "::1");
  EXPECT_EQ(err,
            "rehab-test: warning: --domain is deprecated; use --dds-domain\n"
            "rehab-test: warning: --id is deprecated; use --device-id\n"
            "rehab-test: warning: --device is deprecated; use --model\n"
            "rehab-test: warning: --bind is deprecated; use --listen\n");
}

TEST(CliStyle, LogLevelAppliesToTheWarningsOfParsing) {
  Tool t;
  std::optional<int> rc;
  const std::string err = capture_stderr([&] { rc = parse(t.style, {"--log-level=error", "--id", "d3"}); });
  rehab::log::set_threshold(Level::kInfo);
  EXPECT_FALSE(rc);
  EXPECT_EQ(t.id, "d3");
  EXPECT_EQ(err, "") << "--log-level error shows no deprecation warning";
}

TEST(CliStyle, OldSpellingsKeepTheChecks) {
  Tool t;
  std::optional<int> rc;
  const std::string err = capture_stderr([&] { rc = parse(t.style, {"--id", "d", "--domain", "999"}); });
  EXPECT_EQ(rc, rehab::cli::kUsage) << err;
}

TEST(CliStyle, UsageErrorsExit64WithOneLine) {
  for (const std::vector<const char*>& args :
       {std::vector<const char*>{"--dds-domain", "3"},                    // --device-id missing
        std::vector<const char*>{"--device-id", "d", "--no-such"},         // unknown option
        std::vector<const char*>{"--device-id", "d", "--model", "arm"},    // not a model
        std::vector<const char*>{"--device-id", "d", "--log-level", "loud"}}) {
    Tool t;
    std::optional<int> rc;
    const std::string err = capture_stderr([&] { rc = parse(t.style, args); });
    EXPECT_EQ(rc, 64) << args.front() << ": " << err;
    EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
    EXPECT_EQ(err.rfind("rehab-test: error: ", 0), 0u) << err;
  }
}

TEST(CliStyle, HelpNamesTheExitCodesAndHidesOldSpellings) {
  Tool t;
  const std::string help = t.app.help();
  for (const char* name : {"--dds-domain", "--dds-profile", "--device-id", "--model", "--listen", "--db", "--json",
                           "--log-level", "Exit codes:", "64  usage", "70  internal error", "75  temporary failure",
                           "2   not found"})
    EXPECT_NE(help.find(name), std::string::npos) << name << " not in\n" << help;
  for (const char* old : {"--domain", "--profile", "--id ", "--bind", "--host", "--device "})
    EXPECT_EQ(help.find(old), std::string::npos) << old << " shown in\n" << help;
  // A tool without DDS never meets the transport fault: no 75 in its help.
  CLI::App bare{"rehab-bare"};
  rehab::cli::Style plain(bare, "rehab-bare", Style::kTool);
  EXPECT_EQ(bare.help().find("75  "), std::string::npos) << bare.help();
  EXPECT_NE(bare.help().find("64  usage"), std::string::npos) << bare.help();
}

}  // namespace
