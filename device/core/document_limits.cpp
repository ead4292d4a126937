#include "device/core/document_limits.hpp"

#include "device/core/utf8.hpp"

#include <charconv>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <map>
#include <system_error>

namespace rehab::doc {

namespace detail {
std::string too_deep(std::size_t max_depth) {
  return "nested deeper than " + std::to_string(max_depth) + " levels (arrays, objects and tables)";
}
std::string too_long(bool key, std::size_t max_bytes) {
  return std::string(key ? "a key" : "a string") + " longer than " + std::to_string(max_bytes) + " bytes";
}
std::string short_path(std::string path) {
  // Paths in messages stay readable: a deep one is cut (at a character boundary).
  if (path.size() <= 100) return path;
  std::size_t n = 97;
  while (n > 0 && (static_cast<unsigned char>(path[n]) & 0xC0U) == 0x80U) --n;
  return path.substr(0, n) + "...";
}
std::string too_many(bool object, std::size_t max_items) {
  return std::string(object ? "an object or table with more than " : "an array with more than ") +
         std::to_string(max_items) + (object ? " members" : " elements");
}
}  // namespace detail

namespace {

constexpr std::size_t npos = utf8::npos;

// Offset of the first byte that is not part of valid UTF-8, or npos.
std::size_t first_invalid_utf8(std::string_view s) { return utf8::first_invalid(s); }

// A Problem at a byte offset: line and column counted up to it.
Problem at(std::string_view text, std::size_t offset, std::string path, std::string message) {
  Problem p;
  p.line = 1;
  std::size_t line_start = 0;
  for (std::size_t i = 0; i < offset && i < text.size(); ++i)
    if (text[i] == '\n') {
      ++p.line;
      line_start = i + 1;
    }
  p.column = offset - line_start + 1;
  p.path = detail::short_path(std::move(path));
  p.message = std::move(message);
  return p;
}

std::string utf8_message(std::string_view text, std::size_t offset) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "invalid UTF-8 (byte 0x%02X)", static_cast<unsigned>(static_cast<unsigned char>(text[offset])));
  return buf;
}

// Printable, bounded excerpt of a token for messages (tokens checked here are ASCII).
std::string excerpt(std::string_view token) {
  if (token.size() <= 40) return std::string(token);
  return std::string(token.substr(0, 37)) + "...";
}

bool digit(char c) { return c >= '0' && c <= '9'; }

// True when a JSON number token that std::from_chars called out of range is
// too large (rather than too small: 1e-400 reads as 0, as nlohmann reads it).
bool overflows(std::string_view t) {
  std::size_t i = 0;
  if (i < t.size() && t[i] == '-') ++i;
  long long magnitude = 0;  // decimal exponent of the first significant digit
  bool found = false;
  long long int_digits = 0;
  for (; i < t.size() && digit(t[i]); ++i) {
    if (!found && t[i] != '0') found = true;
    if (found) ++int_digits;
  }
  if (found) magnitude = int_digits - 1;
  if (i < t.size() && t[i] == '.') {
    ++i;
    long long zeros = 0;
    for (; i < t.size() && digit(t[i]); ++i) {
      if (!found) {
        if (t[i] == '0') {
          ++zeros;
        } else {
          found = true;
          magnitude = -(zeros + 1);
        }
      }
    }
  }
  if (!found) return false;  // zero
  long long exp = 0;
  if (i < t.size() && (t[i] == 'e' || t[i] == 'E')) {
    ++i;
    bool neg = false;
    if (i < t.size() && (t[i] == '+' || t[i] == '-')) neg = t[i++] == '-';
    for (; i < t.size() && digit(t[i]); ++i) exp = exp < 1'000'000'000 ? exp * 10 + (t[i] - '0') : exp;
    if (neg) exp = -exp;
  }
  return magnitude + exp > 0;
}

// The path segments of the containers being scanned.
struct Frame {
  bool object = false;
  std::size_t items = 0;   // elements started (array) or keys seen (object)
  std::string key;         // the current member's key (object); may be empty
  bool expect_key = false; // object: the next string is a key
};

std::string path_of(const std::vector<Frame>& frames) {
  std::string p;
  for (const auto& f : frames) {
    if (f.object) {
      if (f.items == 0) continue;
      if (!p.empty()) p += '.';
      p += f.key;
    } else {
      if (f.items == 0) continue;
      p += "[" + std::to_string(f.items - 1) + "]";
    }
  }
  return p;
}

// Keys in messages: bounded, and only up to the first byte that is not UTF-8
// (the key may be the problem).
std::string shown_key(std::string_view raw) {
  const std::size_t bad = first_invalid_utf8(raw);
  std::string_view k = bad == npos ? raw : raw.substr(0, bad);
  if (k.size() > 64) {
    std::size_t n = 61;
    while (n > 0 && (static_cast<unsigned char>(k[n]) & 0xC0U) == 0x80U) --n;
    return std::string(k.substr(0, n)) + "...";
  }
  return std::string(k);
}

}  // namespace

std::string Problem::describe() const {
  std::string s;
  if (line > 0) {
    s = "line " + std::to_string(line) + ", column " + std::to_string(column);
    if (!path.empty()) s += " (" + path + ")";
  } else {
    s = path;
  }
  return s.empty() ? message : s + ": " + message;
}

Check check_size(std::size_t bytes, std::size_t max_bytes) {
  if (bytes <= max_bytes) return {};
  return tl::unexpected<Problem>(
      Problem{0, 0, "", "the document is " + std::to_string(bytes) + " bytes, more than " + std::to_string(max_bytes)});
}

Check check_utf8(std::string_view text) {
  const std::size_t bad = first_invalid_utf8(text);
  if (bad == npos) return {};
  return tl::unexpected<Problem>(at(text, bad, "", utf8_message(text, bad)));
}

Check check_json(std::string_view text, const Limits& limits) {
  if (auto s = check_size(text.size(), limits.max_bytes); !s) return s;
  const std::size_t bad = first_invalid_utf8(text);
  std::vector<Frame> frames;
  auto fail_at = [&](std::size_t pos, std::string message) {
    return tl::unexpected<Problem>(at(text, pos, path_of(frames), std::move(message)));
  };
  // A value starts at pos: counts it in its array.
  auto value_starts = [&](std::size_t pos) -> Check {
    if (!frames.empty() && !frames.back().object) {
      Frame& f = frames.back();
      if (++f.items > limits.max_items) return fail_at(pos, detail::too_many(false, limits.max_items));
    }
    return {};
  };
  std::size_t i = 0;
  const std::size_t n = text.size();
  while (i < n) {
    if (i >= bad) return fail_at(bad, utf8_message(text, bad));
    const char c = text[i];
    switch (c) {
      case ' ': case '\t': case '\n': case '\r': case ':':
        ++i;
        break;
      case ',':
        if (!frames.empty() && frames.back().object) frames.back().expect_key = true;
        ++i;
        break;
      case '{':
      case '[': {
        if (auto v = value_starts(i); !v) return v;
        if (frames.size() + 1 > limits.max_depth) return fail_at(i, detail::too_deep(limits.max_depth));
        Frame f;
        f.object = c == '{';
        f.expect_key = f.object;
        frames.push_back(std::move(f));
        ++i;
        break;
      }
      case '}':
      case ']':
        if (!frames.empty()) frames.pop_back();
        ++i;
        break;
      case '"': {
        const bool is_key = !frames.empty() && frames.back().object && frames.back().expect_key;
        if (!is_key)
          if (auto v = value_starts(i); !v) return v;
        const std::size_t start = i + 1;
        std::size_t j = start;
        while (j < n && text[j] != '"') {
          if (j >= bad) {
            if (is_key) {  // name the object the key is in, and the key as far as it is readable
              Frame& f = frames.back();
              ++f.items;
              f.key = shown_key(text.substr(start, j - start));
            }
            return fail_at(bad, utf8_message(text, bad));
          }
          j += text[j] == '\\' ? 2 : 1;
        }
        const std::size_t len = (j < n ? j : n) - start;
        if (is_key) {
          Frame& f = frames.back();
          if (++f.items > limits.max_items) return fail_at(i, detail::too_many(true, limits.max_items));
          f.expect_key = false;
          f.key = shown_key(text.substr(start, std::min(len, std::size_t{64 + 8})));
          if (len > limits.max_string_bytes) return fail_at(i, detail::too_long(true, limits.max_string_bytes));
        } else if (len > limits.max_string_bytes) {
          return fail_at(i, detail::too_long(false, limits.max_string_bytes));
        }
        if (j >= n) return {};  // unterminated: the parser reports it
        i = j + 1;
        break;
      }
      default: {
        if (c == '-' || digit(c)) {
          if (auto v = value_starts(i); !v) return v;
          std::size_t j = i;
          while (j < n && (digit(text[j]) || text[j] == '-' || text[j] == '+' || text[j] == '.' || text[j] == 'e' ||
                           text[j] == 'E'))
            ++j;
          const std::string_view tok = text.substr(i, j - i);
          double v = 0.0;
          const auto r = std::from_chars(tok.data(), tok.data() + tok.size(), v);
          if (r.ec == std::errc::result_out_of_range && overflows(tok))
            return fail_at(i, "the number " + excerpt(tok) + " is outside the range of a double (about 1.8e308)");
          i = j;
        } else if (c >= 'a' && c <= 'z') {  // true, false, null (or garbage the parser reports)
          if (auto v = value_starts(i); !v) return v;
          while (i < n && text[i] >= 'a' && text[i] <= 'z') ++i;
        } else {
          ++i;  // not JSON: the parser reports it
        }
      }
    }
  }
  if (bad != npos) return fail_at(bad, utf8_message(text, bad));
  return {};
}

// ------------------------------------------------------------------ TOML

namespace {

bool bare_key_char(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || digit(c) || c == '_' || c == '-';
}

// The TOML scan: one pass, an explicit stack of inline arrays and tables.
class TomlScan {
 public:
  TomlScan(std::string_view text, const Limits& limits)
      : t_(text), n_(text.size()), lim_(limits), bad_(first_invalid_utf8(text)) {}

  Check run() {
    while (i_ < n_) {
      skip_blank();
      if (i_ >= n_) break;
      if (i_ >= bad_) return fail(bad_, utf8_message(t_, bad_));
      const char c = t_[i_];
      if (c == '\n' || c == '\r') {
        ++i_;
      } else if (c == '#') {
        skip_comment();
      } else if (c == '[') {
        if (auto h = header(); !h) return h;
      } else {
        if (auto kv = key_value(); !kv) return kv;
      }
    }
    if (bad_ != npos) return fail(bad_, utf8_message(t_, bad_));
    return {};
  }

 private:
  struct Key {
    std::size_t parts = 0;
    std::string text;  // as written, for paths
  };
  struct TFrame {
    bool table = false;  // inline table (else inline array)
    std::size_t depth = 0;
    std::size_t items = 0;
    std::string key;  // current member (table)
  };

  tl::unexpected<Problem> fail(std::size_t pos, std::string message) {
    return tl::unexpected<Problem>(at(t_, pos, path(), std::move(message)));
  }
  std::string path() const {
    std::string p = table_path_;
    if (!key_path_.empty()) p += (p.empty() ? "" : ".") + key_path_;
    for (const auto& f : frames_) {
      if (f.items == 0) continue;
      if (f.table) {
        p += (p.empty() ? "" : ".") + f.key;
      } else {
        p += "[" + std::to_string(f.items - 1) + "]";
      }
    }
    return p;
  }

  void skip_blank() {
    while (i_ < n_ && (t_[i_] == ' ' || t_[i_] == '\t')) ++i_;
  }
  void skip_comment() {
    while (i_ < n_ && t_[i_] != '\n') {
      if (i_ >= bad_) return;  // reported by the caller's next round
      ++i_;
    }
  }
  void skip_line() {
    while (i_ < n_ && t_[i_] != '\n' && i_ < bad_) ++i_;
  }

  // A string starting at i_ (one of the four kinds); advances past it.
  // Returns its length, or a Problem (too long, or invalid UTF-8 inside,
  // named with the string's path).
  Expected<std::size_t, Problem> string(bool key) {
    const std::size_t start = i_;
    const char q = t_[i_];
    const bool multi = i_ + 2 < n_ && t_[i_ + 1] == q && t_[i_ + 2] == q;
    if (multi && key) {  // not a key; let the parser say so
      i_ += 3;
      return std::size_t{0};
    }
    i_ += multi ? 3 : 1;
    const std::size_t body = i_;
    std::size_t end = n_;
    while (i_ < n_) {
      if (i_ >= bad_) return tl::unexpected<Problem>(at(t_, bad_, path(), utf8_message(t_, bad_)));
      const char c = t_[i_];
      if (q == '"' && c == '\\') {
        i_ += 2;
        continue;
      }
      if (!multi && c == '\n') {  // unterminated: resynchronise at the line end
        end = i_;
        break;
      }
      if (c == q) {
        if (!multi) {
          end = i_;
          ++i_;
          break;
        }
        if (i_ + 2 < n_ && t_[i_ + 1] == q && t_[i_ + 2] == q) {
          // Up to two more quotes belong to the string ("""a""""" is a"").
          std::size_t k = i_ + 3;
          std::size_t extra = 0;
          while (k < n_ && t_[k] == q && extra < 2) {
            ++k;
            ++extra;
          }
          end = i_ + extra;
          i_ = k;
          break;
        }
      }
      ++i_;
    }
    if (i_ > n_) i_ = n_;
    const std::size_t len = (end > body ? end : body) - body;
    if (len > lim_.max_string_bytes)
      return tl::unexpected<Problem>(at(t_, start, path(), detail::too_long(key, lim_.max_string_bytes)));
    return len;
  }

  // A (dotted) key: its parts up to what follows it ('=' or ']').
  Expected<Key, Problem> key() {
    Key k;
    for (;;) {
      skip_blank();
      if (i_ >= n_) return k;
      if (i_ >= bad_) return tl::unexpected<Problem>(at(t_, bad_, path(), utf8_message(t_, bad_)));
      const std::size_t start = i_;
      const char c = t_[i_];
      if (c == '"' || c == '\'') {
        auto s = string(true);
        if (!s) return tl::unexpected(s.error());
      } else if (bare_key_char(c)) {
        while (i_ < n_ && bare_key_char(t_[i_])) ++i_;
        if (i_ - start > lim_.max_string_bytes)
          return tl::unexpected<Problem>(at(t_, start, path(), detail::too_long(true, lim_.max_string_bytes)));
      } else {
        return k;  // malformed: the parser reports it
      }
      ++k.parts;
      if (k.text.size() < 64) {  // paths in messages stay short
        if (!k.text.empty()) k.text += '.';
        k.text += shown_key(t_.substr(start, std::min<std::size_t>(i_ - start, 72)));
      } else if (!k.text.ends_with("...")) {
        k.text += "...";
      }
      skip_blank();
      if (i_ < n_ && t_[i_] == '.') {
        ++i_;
        continue;
      }
      return k;
    }
  }

  Check depth_ok(std::size_t depth, std::size_t pos) {
    if (depth > lim_.max_depth) return fail(pos, detail::too_deep(lim_.max_depth));
    return {};
  }

  // [a.b] or [[a.b]] at the start of a line.
  Check header() {
    const std::size_t start = i_;
    const bool aot = i_ + 1 < n_ && t_[i_ + 1] == '[';
    i_ += aot ? 2 : 1;
    key_path_.clear();
    table_path_.clear();
    auto k = key();
    if (!k) return tl::unexpected(k.error());
    std::string p = k->text;
    if (aot) p += "[" + std::to_string(aot_count_[k->text]++) + "]";
    // Root (1) + one table per part (+ the array holding the table for [[ ]]).
    if (auto d = depth_ok(1 + k->parts + (aot ? 1 : 0), start); !d) return d;
    table_path_ = std::move(p);
    table_depth_ = k->parts + (aot ? 1 : 0);
    skip_line();  // "]" / "]]" and a comment; anything else is the parser's to report
    return {};
  }

  // key = value at the top level (outside inline containers).
  Check key_value() {
    const std::size_t start = i_;
    key_path_.clear();
    auto k = key();
    if (!k) return tl::unexpected(k.error());
    skip_blank();
    if (k->parts == 0 || i_ >= n_ || t_[i_] != '=') {
      if (i_ == start) ++i_;  // not a key: step over it
      skip_line();
      return {};
    }
    ++i_;
    key_path_ = k->text;
    // Dotted keys create a table per part but the last.
    const std::size_t parent = 1 + table_depth_ + (k->parts - 1);
    if (auto d = depth_ok(parent, start); !d) return d;
    if (auto v = value(parent); !v) return v;
    key_path_.clear();
    skip_line();
    return {};
  }

  // A value at i_ whose table is at depth `parent`; inline arrays and tables
  // are scanned here with an explicit stack.
  Check value(std::size_t parent) {
    frames_.clear();
    if (auto s = value_start(parent); !s) return s;
    while (!frames_.empty()) {
      // inside an inline array or table
      while (i_ < n_ && (t_[i_] == ' ' || t_[i_] == '\t' || t_[i_] == '\n' || t_[i_] == '\r')) ++i_;
      if (i_ >= n_) return {};
      if (i_ >= bad_) return fail(bad_, utf8_message(t_, bad_));
      const char c = t_[i_];
      TFrame& f = frames_.back();
      if (c == '#') {
        skip_comment();
      } else if (c == ',') {
        ++i_;
        if (f.table) expect_key_ = true;
      } else if ((c == ']' && !f.table) || (c == '}' && f.table)) {
        ++i_;
        frames_.pop_back();
        expect_key_ = false;
      } else if (c == ']' || c == '}') {
        ++i_;  // mismatched: the parser reports it
        frames_.pop_back();
      } else if (f.table && expect_key_) {
        const std::size_t start = i_;
        auto k = key();
        if (!k) return tl::unexpected(k.error());
        skip_blank();
        if (k->parts == 0 || i_ >= n_ || t_[i_] != '=') {
          if (i_ == start) ++i_;
          continue;
        }
        ++i_;
        if (++f.items > lim_.max_items) return fail(start, detail::too_many(true, lim_.max_items));
        f.key = k->text;
        expect_key_ = false;
        const std::size_t member_parent = f.depth + (k->parts - 1);
        if (auto d = depth_ok(member_parent, start); !d) return d;
        skip_blank();
        if (auto s = value_start(member_parent); !s) return s;
      } else {
        if (!f.table && ++f.items > lim_.max_items) return fail(i_, detail::too_many(false, lim_.max_items));
        if (auto s = value_start(f.depth); !s) return s;
      }
    }
    return {};
  }

  // One value's first token: a string or scalar is consumed; '[' or '{'
  // pushes a frame at depth parent + 1.
  Check value_start(std::size_t parent) {
    skip_blank();
    if (i_ >= n_) return {};
    if (i_ >= bad_) return fail(bad_, utf8_message(t_, bad_));
    const char c = t_[i_];
    if (c == '[' || c == '{') {
      if (auto d = depth_ok(parent + 1, i_); !d) return d;
      TFrame f;
      f.table = c == '{';
      f.depth = parent + 1;
      frames_.push_back(std::move(f));
      expect_key_ = c == '{';
      ++i_;
      return {};
    }
    if (c == '"' || c == '\'') {
      auto s = string(false);
      if (!s) return tl::unexpected(s.error());
      return {};
    }
    // A number, boolean, date or garbage: up to a separator.
    const std::size_t start = i_;
    while (i_ < n_ && i_ < bad_) {
      const char d = t_[i_];
      if (d == ' ' || d == '\t' || d == '\n' || d == '\r' || d == ',' || d == ']' || d == '}' || d == '#' ||
          d == '[' || d == '{' || d == '"' || d == '\'')
        break;
      ++i_;
    }
    if (i_ == start && i_ < n_ && i_ < bad_) ++i_;  // a lone separator: step over it
    return {};
  }

  std::string_view t_;
  std::size_t n_;
  const Limits& lim_;
  std::size_t bad_;
  std::size_t i_ = 0;
  std::size_t table_depth_ = 0;  // tables below the root opened by the current header
  std::string table_path_;
  std::string key_path_;
  std::vector<TFrame> frames_;
  bool expect_key_ = false;
  std::map<std::string, std::size_t> aot_count_;  // [[name]] headers seen, for paths
};

}  // namespace

Check check_toml(std::string_view text, const Limits& limits) {
  if (auto s = check_size(text.size(), limits.max_bytes); !s) return s;
  return TomlScan(text, limits).run();
}

std::string utf8_safe(std::string_view text) { return utf8::sanitize(text, "?"); }

Result<std::string> read_file(const std::string& path, std::size_t max_bytes, std::string_view what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return error("cannot read " + std::string(what) + " " + path);
  std::string out;
  char buf[64 * 1024];
  while (in) {
    in.read(buf, sizeof buf);
    const auto got = static_cast<std::size_t>(in.gcount());
    if (out.size() + got > max_bytes)
      return error(std::string(what) + " " + path + " is larger than " + std::to_string(max_bytes) + " bytes");
    out.append(buf, got);
  }
  if (in.bad()) return error("read error on " + std::string(what) + " " + path);
  return out;
}

}  // namespace rehab::doc
