#include "device/core/log.hpp"

#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <mutex>

namespace rehab::log {

namespace {

struct State {
  std::mutex mu;  // one line at a time; guards program and style
  std::string program = "rehab";
  Style style = Style::kService;
  std::atomic<int> threshold{static_cast<int>(Level::kInfo)};
  std::atomic<int> journal{-1};  // -1: not decided yet
};

State& state() {
  static State s;  // never destroyed before a detached thread's last line
  return s;
}

bool decide_journal() {
  auto& s = state();
  int j = s.journal.load();
  if (j < 0) {
    j = journal_stream_is(STDERR_FILENO) ? 1 : 0;
    s.journal.store(j);
  }
  return j == 1;
}

const char* label(Level level) {
  switch (level) {
    case Level::kError: return "error: ";
    case Level::kWarning: return "warning: ";
    case Level::kDebug: return "debug: ";
    case Level::kNotice:
    case Level::kInfo: return "";
  }
  return "";
}

long long now_utc_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace

bool journal_stream_is(int fd) {
  const char* v = std::getenv("JOURNAL_STREAM");
  if (v == nullptr || *v == '\0') return false;
  unsigned long long dev = 0, ino = 0;
  if (std::sscanf(v, "%llu:%llu", &dev, &ino) != 2) return false;
  struct stat st {};
  if (::fstat(fd, &st) != 0) return false;
  return static_cast<unsigned long long>(st.st_dev) == dev && static_cast<unsigned long long>(st.st_ino) == ino;
}

void init(std::string_view program, Style style) {
  auto& s = state();
  {
    std::lock_guard l(s.mu);
    s.program = std::string(program);
    s.style = style;
  }
  s.journal.store(journal_stream_is(STDERR_FILENO) ? 1 : 0);
}

void set_threshold(Level t) { state().threshold.store(static_cast<int>(t)); }
Level threshold() { return static_cast<Level>(state().threshold.load()); }
bool enabled(Level level) { return static_cast<int>(level) <= state().threshold.load(); }
bool to_journal() { return decide_journal(); }

std::optional<Level> parse_level(std::string_view n) {
  if (n == "error") return Level::kError;
  if (n == "warning") return Level::kWarning;
  if (n == "notice") return Level::kNotice;
  if (n == "info") return Level::kInfo;
  if (n == "debug") return Level::kDebug;
  return std::nullopt;
}

const char* level_name(Level level) {
  switch (level) {
    case Level::kError: return "error";
    case Level::kWarning: return "warning";
    case Level::kNotice: return "notice";
    case Level::kInfo: return "info";
    case Level::kDebug: return "debug";
  }
  return "info";
}

std::string format_line(Level level, std::string_view message, bool journal, Style style, std::string_view program,
                        long long utc_ms) {
  std::string line;
  line.reserve(message.size() + program.size() + 40);
  if (journal) {
    line += '<';
    line += static_cast<char>('0' + static_cast<int>(level));
    line += '>';
  } else if (style == Style::kService) {
    const std::time_t secs = static_cast<std::time_t>(utc_ms / 1000);
    std::tm tm{};
    gmtime_r(&secs, &tm);
    char buf[64];  // room for any int the compiler imagines
    std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ ", tm.tm_year + 1900, tm.tm_mon + 1,
                  tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, static_cast<int>(utc_ms % 1000));
    line += buf;
  }
  line += program;
  line += ": ";
  line += label(level);
  for (char c : message) line += (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) ? ' ' : c;
  while (!line.empty() && line.back() == ' ') line.pop_back();
  line += '\n';
  return line;
}

void write(Level level, std::string_view message) {
  if (!enabled(level)) return;
  auto& s = state();
  const bool journal = decide_journal();
  std::lock_guard l(s.mu);
  const std::string line = format_line(level, message, journal, s.style, s.program, now_utc_ms());
  std::size_t done = 0;
  while (done < line.size()) {
    const ssize_t n = ::write(STDERR_FILENO, line.data() + done, line.size() - done);
    if (n <= 0) break;  // nowhere left to say it
    done += static_cast<std::size_t>(n);
  }
}

void vwrite(Level level, const char* format, std::va_list args) {
  if (!enabled(level)) return;
  char small[512];
  std::va_list copy;
  va_copy(copy, args);
  const int n = std::vsnprintf(small, sizeof small, format, copy);
  va_end(copy);
  if (n < 0) return;
  if (static_cast<std::size_t>(n) < sizeof small) {
    write(level, std::string_view(small, static_cast<std::size_t>(n)));
    return;
  }
  std::string big(static_cast<std::size_t>(n) + 1, '\0');
  std::vsnprintf(big.data(), big.size(), format, args);
  big.resize(static_cast<std::size_t>(n));
  write(level, big);
}

#define REHAB_LOG_SHORTHAND(fn, level)      \
  void fn(const char* format, ...) {        \
    std::va_list args;                      \
    va_start(args, format);                 \
    vwrite(level, format, args);            \
    va_end(args);                           \
  }
REHAB_LOG_SHORTHAND(error, Level::kError)
REHAB_LOG_SHORTHAND(warning, Level::kWarning)
REHAB_LOG_SHORTHAND(notice, Level::kNotice)
REHAB_LOG_SHORTHAND(info, Level::kInfo)
REHAB_LOG_SHORTHAND(debug, Level::kDebug)
#undef REHAB_LOG_SHORTHAND

}  // namespace rehab::log
