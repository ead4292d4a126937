#pragma once
// Limits on every document the platform parses (plan files and texts, HTTP
// request bodies, TOML/JSON configuration files, calibration CSVs), and the
// checks that enforce them before a parser or a recursive walk sees the text.
//
// Why before: the trees nlohmann::json and toml++ build are copied, dumped,
// converted and destroyed by recursion, so a document nested 100000 levels
// deep overflows the stack wherever it travels; a number beyond double range
// makes nlohmann throw an exception its parse_error handlers do not catch;
// bytes that are not UTF-8 make json::dump() throw. check_json() and
// check_toml() find all of these in one iterative pass over the text (no
// recursion, memory bounded by max_depth) and name the first one by line,
// column and path ("blocks[2].speed_mm_s").
//
// The checks enforce limits, not syntax: a text they accept may still be
// malformed (the parser says so, with its own line and column), but whatever
// it parses into stays within the limits. check_tree() checks a tree that
// was built elsewhere (a JSON value handed to a library function).
//
// Every limit is named here, in one place (the k* presets below).
//
// Thread safety: pure functions. Not for the real-time path (allocates).
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include "device/core/result.hpp"

namespace rehab::doc {

struct Limits {
  std::size_t max_bytes = 0;         // the whole text
  std::size_t max_depth = 0;         // nested arrays / objects / tables; the root is level 1
  std::size_t max_string_bytes = 0;  // one string or key, as written (JSON escapes count as written)
  std::size_t max_items = 0;         // elements of one array, members of one object or inline table
};

// A plan document (TOML or JSON): the web editor's JSON, a plan file, the
// plan_text of a request. Plans nest 4 levels (blocks -> block -> range).
inline constexpr Limits kPlanDocument{256 * 1024, 16, 16 * 1024, 1000};
// A JSON request body of the clinic's HTTP API (it may embed a plan object,
// or a plan text of up to kPlanDocument.max_bytes, escaped).
inline constexpr Limits kRequestBody{1024 * 1024, 32, 512 * 1024, 10000};
// A TOML configuration file of a service (device, CANopen bus, clinic).
inline constexpr Limits kConfigFile{1024 * 1024, 16, 64 * 1024, 10000};

// A calibration CSV (pose-level, marker-level or encoder file). A 10 min
// marker export at 200 Hz with 11 markers is about 80 MB.
struct CsvLimits {
  std::size_t max_bytes = 0;       // the whole input
  std::size_t max_line_bytes = 0;  // one row
};
inline constexpr CsvLimits kCalibrationCsv{256u * 1024 * 1024, 4096};

// The first problem found, and where.
struct Problem {
  std::size_t line = 0;    // 1-based; 0 for the document as a whole
  std::size_t column = 0;  // 1-based, in bytes
  std::string path;        // "blocks[2].speed_mm_s"; empty at the top level; cut to 100 bytes
  std::string message;     // what is wrong and the limit, one line
  // "line 3, column 17 (blocks[2].speed_mm_s): <message>"; parts that are
  // unknown are left out.
  std::string describe() const;
};
using Check = Expected<void, Problem>;

// The size alone: a Problem for a text longer than limits.max_bytes.
Check check_size(std::size_t bytes, std::size_t max_bytes);
// The whole text is UTF-8 (no overlong forms, surrogates or code points
// beyond U+10FFFF); the problem names the first bad byte.
Check check_utf8(std::string_view text);
// A JSON text: size, UTF-8, nesting depth, string and key lengths, array and
// object sizes, and numbers within double range (1e400 is refused; 1e-400,
// which reads as 0, is not).
Check check_json(std::string_view text, const Limits& limits);
// A TOML text: size, UTF-8, depth (table headers, dotted keys, inline arrays
// and tables all nest), string and key lengths, inline array and table sizes.
// Numbers out of range are left to toml++, which reports them with their line.
Check check_toml(std::string_view text, const Limits& limits);

// The text with every ill-formed UTF-8 subpart replaced by '?'
// (utf8::sanitize, device/core/utf8.hpp): for messages that quote input (a
// parser's "last read: ..." may cut a character in two), which must stay
// valid in a JSON response.
std::string utf8_safe(std::string_view text);

// Reads a whole file, refusing one larger than max_bytes before reading it
// all. Errors name the file: "cannot read plan file x.toml", "plan file
// x.toml is larger than 262144 bytes". `what` is e.g. "plan file".
Result<std::string> read_file(const std::string& path, std::size_t max_bytes, std::string_view what);

// A tree built elsewhere (Json: nlohmann::json or a type with its interface):
// depth, string lengths, array and object sizes, with the path of the first
// offending value. Iterative: safe on any depth.
template <class Json>
Check check_tree(const Json& root, const Limits& limits);

// ------------------------------------------------------------ implementation

namespace detail {
std::string too_deep(std::size_t max_depth);
std::string too_long(bool key, std::size_t max_bytes);
std::string too_many(bool object, std::size_t max_items);
std::string short_path(std::string path);
}  // namespace detail

template <class Json>
Check check_tree(const Json& root, const Limits& limits) {
  struct Node {
    const Json* value;
    std::size_t parent;      // index in nodes; npos for the root
    const std::string* key;  // member name, or nullptr for an array element
    std::size_t index;       // array element index
    std::size_t depth;
  };
  constexpr std::size_t npos = static_cast<std::size_t>(-1);
  std::vector<Node> nodes{{&root, npos, nullptr, 0, 1}};
  std::vector<std::size_t> todo{0};
  auto path_of = [&nodes](std::size_t i) {
    std::vector<std::size_t> chain;
    for (; i != npos && nodes[i].parent != npos; i = nodes[i].parent) chain.push_back(i);
    std::string p;
    for (auto it = chain.rbegin(); it != chain.rend(); ++it) {
      const Node& n = nodes[*it];
      if (n.key != nullptr) {
        if (!p.empty()) p += '.';
        p += *n.key;
      } else {
        p += "[" + std::to_string(n.index) + "]";
      }
    }
    return p;
  };
  auto problem = [&](std::size_t i, std::string message) {
    return tl::unexpected<Problem>(Problem{0, 0, detail::short_path(path_of(i)), std::move(message)});
  };
  while (!todo.empty()) {
    const std::size_t i = todo.back();
    todo.pop_back();
    const Json& v = *nodes[i].value;
    const std::size_t depth = nodes[i].depth;
    if (v.is_object() || v.is_array()) {
      if (depth > limits.max_depth) return problem(i, detail::too_deep(limits.max_depth));
      if (v.size() > limits.max_items) return problem(i, detail::too_many(v.is_object(), limits.max_items));
      if (v.is_object()) {
        for (auto it = v.begin(); it != v.end(); ++it) {
          if (it.key().size() > limits.max_string_bytes) return problem(i, detail::too_long(true, limits.max_string_bytes));
          nodes.push_back({&it.value(), i, &it.key(), 0, depth + 1});
          todo.push_back(nodes.size() - 1);
        }
      } else {
        std::size_t k = 0;
        for (auto it = v.begin(); it != v.end(); ++it, ++k) {
          nodes.push_back({&*it, i, nullptr, k, depth + 1});
          todo.push_back(nodes.size() - 1);
        }
      }
    } else if (v.is_string()) {
      if (v.template get_ref<const std::string&>().size() > limits.max_string_bytes)
        return problem(i, detail::too_long(false, limits.max_string_bytes));
    }
  }
  return {};
}

}  // namespace rehab::doc
