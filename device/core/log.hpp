#pragma once
// The one logging facility of the rehab-* programs: one line per message on
// stderr, with a severity that journald understands.
//
// Under systemd (stderr is the journal: $JOURNAL_STREAM names stderr's
// device and inode, sd_journal_stream_fd(3)) a line carries the sd-daemon
// priority prefix and no timestamp (the journal stamps it itself):
//   <4>rehab-recorder: warning: site database: ... 
// `journalctl -p warning` then shows it, and the priority colours it. On a
// terminal or a pipe a service's line starts with its UTC time, a tool's
// (rehab-console, rehab-review, ...: Style::kTool) does not:
//   2026-12-24T07:31:02.518Z rehab-recorder: warning: site database: ...
//   rehab-review: error: no session s-1
// Messages below the threshold (--log-level, default info) are dropped.
//
// Thread safety: every function may be called from any thread; a line is
// written with one write(2) under a mutex, so lines of concurrent threads
// never interleave. NOT real-time safe: it formats into a std::string and
// takes a lock. The control thread never calls it; it hands its messages to
// a non-real-time thread (the publisher) as before.
#include <cstdarg>
#include <optional>
#include <string>
#include <string_view>

namespace rehab::log {

// syslog(3) priorities, as journald shows them (the numbers are the prefix).
enum class Level : int { kError = 3, kWarning = 4, kNotice = 5, kInfo = 6, kDebug = 7 };

// How a line looks off the journal: services stamp their lines, tools don't.
enum class Style { kService, kTool };

// Once, early in main (before threads start is best, but any time is safe):
// the program name that begins every line and the style. Until then lines
// are "rehab: ..." in the service style.
void init(std::string_view program, Style style);

// Lines of a lower severity than `threshold` are dropped (default kInfo).
void set_threshold(Level threshold);
Level threshold();
bool enabled(Level level);

// "error", "warning", "notice", "info", "debug" (what --log-level takes).
std::optional<Level> parse_level(std::string_view name);
const char* level_name(Level level);

// True when stderr is the journal's stream (decided once, at init()).
bool to_journal();

// Writes one line: the message's control characters (a newline in an error
// text) become spaces, so one message is always one journal entry.
void write(Level level, std::string_view message);

// printf-style shorthands.
void error(const char* format, ...) __attribute__((format(printf, 1, 2)));
void warning(const char* format, ...) __attribute__((format(printf, 1, 2)));
void notice(const char* format, ...) __attribute__((format(printf, 1, 2)));
void info(const char* format, ...) __attribute__((format(printf, 1, 2)));
void debug(const char* format, ...) __attribute__((format(printf, 1, 2)));
void vwrite(Level level, const char* format, std::va_list args);

// The line write() produces, without writing it (for the tests).
// `utc_ms`: the time stamped on it in the service style off the journal.
std::string format_line(Level level, std::string_view message, bool journal, Style style, std::string_view program,
                        long long utc_ms);

// Does $JOURNAL_STREAM ("DEV:INO") name the file open on `fd`?
bool journal_stream_is(int fd);

}  // namespace rehab::log
