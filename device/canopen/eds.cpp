#include "device/canopen/eds.hpp"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <vector>

namespace rehab::canopen {

std::string_view to_string(EdsObjectType t) noexcept {
  switch (t) {
    case EdsObjectType::null_: return "NULL";
    case EdsObjectType::domain: return "DOMAIN";
    case EdsObjectType::deftype: return "DEFTYPE";
    case EdsObjectType::defstruct: return "DEFSTRUCT";
    case EdsObjectType::var: return "VAR";
    case EdsObjectType::array: return "ARRAY";
    case EdsObjectType::record: return "RECORD";
  }
  return "?";
}

std::string_view to_string(EdsAccess a) noexcept {
  switch (a) {
    case EdsAccess::ro: return "ro";
    case EdsAccess::wo: return "wo";
    case EdsAccess::rw: return "rw";
    case EdsAccess::rwr: return "rwr";
    case EdsAccess::rww: return "rww";
    case EdsAccess::const_: return "const";
  }
  return "?";
}

namespace {

struct TypeInfo {
  std::uint16_t index;
  std::string_view name;
  unsigned bits;   // 0: variable length
  bool is_signed;
  bool integer;    // a whole number (BOOLEAN, INTEGERn, UNSIGNEDn)
};

constexpr TypeInfo kTypes[] = {
    {0x0001, "BOOLEAN", 1, false, true},         {0x0002, "INTEGER8", 8, true, true},
    {0x0003, "INTEGER16", 16, true, true},       {0x0004, "INTEGER32", 32, true, true},
    {0x0005, "UNSIGNED8", 8, false, true},       {0x0006, "UNSIGNED16", 16, false, true},
    {0x0007, "UNSIGNED32", 32, false, true},     {0x0008, "REAL32", 32, true, false},
    {0x0009, "VISIBLE_STRING", 0, false, false}, {0x000A, "OCTET_STRING", 0, false, false},
    {0x000B, "UNICODE_STRING", 0, false, false}, {0x000C, "TIME_OF_DAY", 48, false, false},
    {0x000D, "TIME_DIFFERENCE", 48, false, false}, {0x000F, "DOMAIN", 0, false, false},
    {0x0010, "INTEGER24", 24, true, true},       {0x0011, "REAL64", 64, true, false},
    {0x0012, "INTEGER40", 40, true, true},       {0x0013, "INTEGER48", 48, true, true},
    {0x0014, "INTEGER56", 56, true, true},       {0x0015, "INTEGER64", 64, true, true},
    {0x0016, "UNSIGNED24", 24, false, true},     {0x0018, "UNSIGNED40", 40, false, true},
    {0x0019, "UNSIGNED48", 48, false, true},     {0x001A, "UNSIGNED56", 56, false, true},
    {0x001B, "UNSIGNED64", 64, false, true},
};

const TypeInfo* type_info(std::uint16_t t) noexcept {
  for (const auto& i : kTypes) {
    if (i.index == t) return &i;
  }
  return nullptr;
}

std::string lower(std::string_view s) {
  std::string o(s);
  for (auto& c : o) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return o;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  return s;
}

std::string hex4(std::uint32_t v) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%04X", v);
  return b;
}

// Integer in CiA 306 notation: decimal, 0x hex, leading-0 octal, optional '-'.
// Magnitude up to 2^64 - 1; `negative` set for a leading '-'.
bool parse_magnitude(std::string_view s, std::uint64_t& out, bool& negative) {
  s = trim(s);
  negative = false;
  if (!s.empty() && (s.front() == '-' || s.front() == '+')) {
    negative = s.front() == '-';
    s.remove_prefix(1);
  }
  if (s.empty()) return false;
  unsigned base = 10;
  if (s.size() > 2 && s[0] == '0' && (s[1] == 'x' || s[1] == 'X')) {
    base = 16;
    s.remove_prefix(2);
  } else if (s.size() > 1 && s[0] == '0') {
    base = 8;
    s.remove_prefix(1);
  }
  std::uint64_t v = 0;
  for (char c : s) {
    unsigned d;
    if (c >= '0' && c <= '9') d = static_cast<unsigned>(c - '0');
    else if (c >= 'a' && c <= 'f') d = static_cast<unsigned>(c - 'a' + 10);
    else if (c >= 'A' && c <= 'F') d = static_cast<unsigned>(c - 'A' + 10);
    else return false;
    if (d >= base) return false;
    if (v > (std::numeric_limits<std::uint64_t>::max() - d) / base) return false;
    v = v * base + d;
  }
  out = v;
  return true;
}

// A number that must fit `bits` (unsigned unless is_signed); stored as int64 (UNSIGNED64 wraps).
bool parse_typed(std::string_view s, const TypeInfo& t, std::int64_t& out) {
  std::uint64_t m;
  bool neg;
  if (!parse_magnitude(s, m, neg)) return false;
  if (t.index == 0x0001) {  // BOOLEAN
    if (neg || m > 1) return false;
    out = static_cast<std::int64_t>(m);
    return true;
  }
  if (t.is_signed) {
    const std::uint64_t max_pos = t.bits >= 64 ? std::uint64_t{INT64_MAX} : (std::uint64_t{1} << (t.bits - 1)) - 1;
    if (neg ? m > max_pos + 1 : m > max_pos) return false;
    out = neg ? -static_cast<std::int64_t>(m - 1) - 1 : static_cast<std::int64_t>(m);
    return true;
  }
  if (neg) return m == 0 ? (out = 0, true) : false;
  if (t.bits < 64 && m > (std::uint64_t{1} << t.bits) - 1) return false;
  out = static_cast<std::int64_t>(m);
  return true;
}

struct Key {
  std::string value;
  int line = 0;
};
struct Section {
  std::string name;  // as written
  int line = 0;
  std::map<std::string, Key> keys;  // lower-case key
};

class Parser {
 public:
  Parser(std::string_view text, std::string_view source) : text_(text), src_(source) {}

  Result<Eds> run() {
    if (text_.size() > (16u << 20)) return fail(0, "larger than 16 MiB: not an EDS");
    if (auto ok = split(); !ok) return tl::unexpected(ok.error());
    Eds eds;
    eds.source = src_;
    if (auto ok = device_info(eds); !ok) return tl::unexpected(ok.error());
    std::map<std::uint16_t, int> listed;  // index -> line of its list entry
    for (const char* list : {"mandatoryobjects", "optionalobjects", "manufacturerobjects"}) {
      if (auto ok = object_list(list, listed); !ok) return tl::unexpected(ok.error());
    }
    if (listed.empty()) return fail(0, "no [MandatoryObjects] / [OptionalObjects] / [ManufacturerObjects] lists any object");
    // Every object section is listed, and every listed object has a section.
    for (const auto& [lname, sec] : sections_) {
      std::uint16_t index = 0;
      std::string rest;
      if (!object_section_name(sec.name, index, rest)) continue;
      std::optional<std::uint8_t> sub;
      if (rest.rfind("sub", 0) == 0 && rest.size() >= 4 && rest.size() <= 5 &&
          rest.find_first_not_of("0123456789abcdef", 3) == std::string::npos) {
        sub = static_cast<std::uint8_t>(std::stoul(rest.substr(3), nullptr, 16));
      } else if (!rest.empty() && rest != "name" && rest != "value") {
        return fail(sec.line, "[" + sec.name + "] is not an object section ([IIII], [IIIIsubS], [IIIIName], [IIIIValue])");
      }
      if (!listed.count(index)) {
        return fail(sec.line, "[" + sec.name + "]: object " + hex4(index) + " is not in any object list");
      }
      if (sub) {
        if (auto [it, fresh] = subs_[index].emplace(*sub, &sec); !fresh) {
          return fail(sec.line, "[" + sec.name + "]: sub-index " + std::to_string(*sub) + " of " + hex4(index) +
                                    " also at line " + std::to_string(it->second->line));
        }
      }
    }
    for (const auto& [index, line] : listed) {
      auto obj = object(index, line);
      if (!obj) return tl::unexpected(obj.error());
      eds.objects.emplace(index, std::move(*obj));
    }
    for (const auto& [index, subs] : subs_) {
      const EdsObject& o = eds.objects.at(index);
      if (o.entries.size() == 1 && o.entries.count(0) && o.type != EdsObjectType::array && o.type != EdsObjectType::record &&
          o.type != EdsObjectType::defstruct) {
        return fail(subs.begin()->second->line, "[" + subs.begin()->second->name + "]: object " + hex4(index) + " is a " +
                                                    std::string(to_string(o.type)) + ", it has no sub-indices");
      }
    }
    if (auto ok = check_pdo_mappings(eds); !ok) return tl::unexpected(ok.error());
    eds.dcf = sections_.count("devicecomissioning") != 0;
    return eds;
  }

 private:
  tl::unexpected<Error> fail(int line, const std::string& what) const {
    return error(line > 0 ? std::string(src_) + ":" + std::to_string(line) + ": " + what : std::string(src_) + ": " + what);
  }

  Status split() {
    Section* cur = nullptr;
    int line = 0;
    std::size_t pos = 0;
    while (pos <= text_.size()) {
      const std::size_t nl = text_.find('\n', pos);
      std::string_view raw = text_.substr(pos, nl == std::string_view::npos ? std::string_view::npos : nl - pos);
      pos = nl == std::string_view::npos ? text_.size() + 1 : nl + 1;
      ++line;
      const std::string_view l = trim(raw);
      if (l.empty() || l.front() == ';' || l.front() == '#') continue;
      if (l.front() == '[') {
        if (l.back() != ']' || l.size() < 3) return fail(line, "malformed section header '" + std::string(l) + "'");
        const std::string name(trim(l.substr(1, l.size() - 2)));
        auto [it, fresh] = sections_.emplace(lower(name), Section{name, line, {}});
        if (!fresh) {
          return fail(line, "section [" + name + "] appears twice (first at line " + std::to_string(it->second.line) + ")");
        }
        cur = &it->second;
        continue;
      }
      const std::size_t eq = l.find('=');
      if (eq == std::string_view::npos || eq == 0) {
        return fail(line, "'" + std::string(l.substr(0, 40)) + "' is not a section header, a key=value line or a comment");
      }
      if (cur == nullptr) return fail(line, "key outside a section");
      const std::string key = lower(trim(l.substr(0, eq)));
      auto [it, fresh] = cur->keys.emplace(key, Key{std::string(trim(l.substr(eq + 1))), line});
      if (!fresh) {
        return fail(line, "[" + cur->name + "] " + std::string(trim(l.substr(0, eq))) + " appears twice (first at line " +
                              std::to_string(it->second.line) + ")");
      }
    }
    return {};
  }

  const Section* section(const std::string& lname) const {
    auto it = sections_.find(lname);
    return it == sections_.end() ? nullptr : &it->second;
  }

  Result<std::uint32_t> number(const Section& s, const char* key, std::uint32_t max) const {
    const auto& k = s.keys.at(key);
    std::uint64_t m;
    bool neg;
    if (!parse_magnitude(k.value, m, neg) || neg || m > max) {
      return fail(k.line, "[" + s.name + "] " + key + " '" + k.value + "' is not a number of 0.." + std::to_string(max));
    }
    return static_cast<std::uint32_t>(m);
  }

  Status device_info(Eds& eds) const {
    const Section* d = section("deviceinfo");
    if (!d) return fail(0, "no [DeviceInfo] section");
    if (auto it = d->keys.find("vendorname"); it != d->keys.end()) eds.vendor_name = it->second.value;
    if (auto it = d->keys.find("productname"); it != d->keys.end()) eds.product_name = it->second.value;
    for (const auto& [key, dst] : {std::pair<const char*, std::uint32_t*>{"vendornumber", &eds.vendor_number},
                                  std::pair<const char*, std::uint32_t*>{"productnumber", &eds.product_number}}) {
      if (!d->keys.count(key)) continue;
      auto n = number(*d, key, 0xFFFF'FFFFu);
      if (!n) return tl::unexpected(n.error());
      *dst = *n;
    }
    return {};
  }

  Status object_list(const char* lname, std::map<std::uint16_t, int>& listed) const {
    const Section* s = section(lname);
    if (!s) return {};
    if (!s->keys.count("supportedobjects")) return fail(s->line, "[" + s->name + "] has no SupportedObjects");
    auto n = number(*s, "supportedobjects", 0xFFFF);
    if (!n) return tl::unexpected(n.error());
    for (const auto& [key, k] : s->keys) {
      if (key == "supportedobjects") continue;
      std::uint64_t i;
      bool neg;
      if (!parse_magnitude(key, i, neg) || neg || i < 1 || i > *n || key.find_first_not_of("0123456789") != std::string::npos) {
        return fail(k.line, "[" + s->name + "] key '" + key + "' is not an entry 1.." + std::to_string(*n) +
                                " of SupportedObjects");
      }
    }
    for (std::uint32_t i = 1; i <= *n; ++i) {
      auto it = s->keys.find(std::to_string(i));
      if (it == s->keys.end()) {
        return fail(s->line, "[" + s->name + "] SupportedObjects=" + std::to_string(*n) + " but entry " +
                                 std::to_string(i) + " is missing");
      }
      std::uint64_t idx;
      bool neg;
      if (!parse_magnitude(it->second.value, idx, neg) || neg || idx == 0 || idx > 0xFFFF) {
        return fail(it->second.line, "[" + s->name + "] " + std::to_string(i) + "='" + it->second.value +
                                         "' is not an object index");
      }
      const auto index = static_cast<std::uint16_t>(idx);
      if (auto [e, fresh] = listed.emplace(index, it->second.line); !fresh) {
        return fail(it->second.line, "object " + hex4(index) + " is listed twice (first at line " +
                                         std::to_string(e->second) + ")");
      }
    }
    return {};
  }

  // "6060" -> index, ""; "1018sub2" -> index, "sub2"; "1018Name" -> index, "name".
  static bool object_section_name(const std::string& name, std::uint16_t& index, std::string& rest) {
    if (name.size() < 4) return false;
    for (std::size_t i = 0; i < 4; ++i) {
      if (!std::isxdigit(static_cast<unsigned char>(name[i]))) return false;
    }
    index = static_cast<std::uint16_t>(std::stoul(name.substr(0, 4), nullptr, 16));
    rest = lower(std::string_view(name).substr(4));
    return true;
  }

  Result<EdsEntry> entry(const Section& s, std::uint16_t index, std::uint8_t sub, const EdsEntry* inherit) const {
    EdsEntry e;
    e.index = index;
    e.sub = sub;
    e.line = s.line;
    const std::string who = "[" + s.name + "] ";
    auto get = [&](const char* k) -> const Key* {
      auto it = s.keys.find(k);
      return it == s.keys.end() ? nullptr : &it->second;
    };
    if (const Key* k = get("parametername")) e.name = k->value;
    else if (inherit) e.name = inherit->name;
    else return fail(s.line, who + "has no ParameterName");
    if (const Key* k = get("datatype")) {
      std::uint64_t t;
      bool neg;
      if (!parse_magnitude(k->value, t, neg) || neg || t > 0xFFFF || !type_info(static_cast<std::uint16_t>(t))) {
        return fail(k->line, who + "DataType '" + k->value + "' is not a CANopen data type");
      }
      e.data_type = static_cast<std::uint16_t>(t);
    } else if (inherit) {
      e.data_type = inherit->data_type;
    } else {
      return fail(s.line, who + "has no DataType");
    }
    if (const Key* k = get("accesstype")) {
      const std::string a = lower(k->value);
      if (a == "ro") e.access = EdsAccess::ro;
      else if (a == "wo") e.access = EdsAccess::wo;
      else if (a == "rw") e.access = EdsAccess::rw;
      else if (a == "rwr") e.access = EdsAccess::rwr;
      else if (a == "rww") e.access = EdsAccess::rww;
      else if (a == "const") e.access = EdsAccess::const_;
      else return fail(k->line, who + "AccessType '" + k->value + "' is not ro, wo, rw, rwr, rww or const");
    } else if (inherit) {
      e.access = inherit->access;
    } else {
      return fail(s.line, who + "has no AccessType");
    }
    if (const Key* k = get("pdomapping")) {
      if (k->value != "0" && k->value != "1") return fail(k->line, who + "PDOMapping '" + k->value + "' is not 0 or 1");
      e.pdo_mapping = k->value == "1";
    } else if (inherit) {
      e.pdo_mapping = inherit->pdo_mapping;
    }
    const TypeInfo& t = *type_info(e.data_type);
    auto value = [&](const Key& k, const char* what, std::optional<std::int64_t>& out, bool* node_rel) -> Status {
      std::string v = lower(k.value);
      if (node_rel) {
        *node_rel = false;
        if (const auto p = v.find("$nodeid"); p != std::string::npos) {
          *node_rel = true;
          v.erase(p, 7);
          v = std::string(trim(v));
          if (!v.empty() && v.front() == '+') v.erase(0, 1);
          else if (!v.empty() && v.back() == '+') v.pop_back();
          else if (!v.empty()) return fail(k.line, who + what + " '" + k.value + "' is not $NODEID+value");
          if (v.empty()) v = "0";
        }
      }
      std::int64_t n;
      if (!parse_typed(v, t, n)) {
        return fail(k.line, who + what + " '" + k.value + "' is not a " + std::string(t.name) + " value");
      }
      out = n;
      return {};
    };
    if (const Key* k = get("defaultvalue")) {
      e.default_text = k->value;
      if (t.integer && !k->value.empty()) {
        if (auto ok = value(*k, "DefaultValue", e.default_value, &e.default_plus_node_id); !ok) return tl::unexpected(ok.error());
      }
    } else if (inherit) {
      e.default_text = inherit->default_text;
      e.default_value = inherit->default_value;
      e.default_plus_node_id = inherit->default_plus_node_id;
    }
    if (const Key* k = get("parametervalue")) e.parameter_value = k->value;
    if (t.integer) {
      if (const Key* k = get("lowlimit"); k && !k->value.empty()) {
        if (auto ok = value(*k, "LowLimit", e.low, nullptr); !ok) return tl::unexpected(ok.error());
      }
      if (const Key* k = get("highlimit"); k && !k->value.empty()) {
        if (auto ok = value(*k, "HighLimit", e.high, nullptr); !ok) return tl::unexpected(ok.error());
      }
      if (e.low && e.high && *e.low > *e.high) return fail(s.line, who + "LowLimit exceeds HighLimit");
      if (e.default_value && !e.default_plus_node_id &&
          ((e.low && *e.default_value < *e.low) || (e.high && *e.default_value > *e.high))) {
        return fail(s.line, who + "DefaultValue " + e.default_text + " is outside LowLimit..HighLimit");
      }
    }
    return e;
  }

  Result<EdsObject> object(std::uint16_t index, int listed_line) const {
    const std::string key = lower(hex4(index).substr(2));
    const Section* s = section(key);
    if (!s) return fail(listed_line, "object " + hex4(index) + " is listed but has no section [" + hex4(index).substr(2) + "]");
    EdsObject o;
    o.index = index;
    o.line = s->line;
    const std::string who = "[" + s->name + "] ";
    auto it = s->keys.find("parametername");
    if (it == s->keys.end()) return fail(s->line, who + "has no ParameterName");
    o.name = it->second.value;
    if (auto ot = s->keys.find("objecttype"); ot != s->keys.end()) {
      std::uint64_t v;
      bool neg;
      if (!parse_magnitude(ot->second.value, v, neg) || neg ||
          (v != 0 && v != 2 && v != 5 && v != 6 && v != 7 && v != 8 && v != 9)) {
        return fail(ot->second.line, who + "ObjectType '" + ot->second.value +
                                         "' is not 0x2 DOMAIN, 0x5 DEFTYPE, 0x6 DEFSTRUCT, 0x7 VAR, 0x8 ARRAY or 0x9 RECORD");
      }
      o.type = static_cast<EdsObjectType>(v);
    }
    const bool compound = o.type == EdsObjectType::array || o.type == EdsObjectType::record ||
                          o.type == EdsObjectType::defstruct;
    if (!compound) {
      auto e = entry(*s, index, 0, nullptr);
      if (!e) return tl::unexpected(e.error());
      o.entries.emplace(0, std::move(*e));
      o.sub_number = 1;
      return o;
    }
    if (auto c = s->keys.find("compactsubobj"); c != s->keys.end()) {
      // CompactSubObj=n: sub 0 (UNSIGNED8, ro, n) and subs 1..n of the object's own type.
      if (o.type != EdsObjectType::array) return fail(c->second.line, who + "CompactSubObj is for ARRAY objects");
      std::uint64_t n;
      bool neg;
      if (!parse_magnitude(c->second.value, n, neg) || neg || n < 1 || n > 254) {
        return fail(c->second.line, who + "CompactSubObj '" + c->second.value + "' is not 1..254");
      }
      EdsEntry count;
      count.index = index;
      count.name = "Highest sub-index supported";
      count.data_type = 0x0005;
      count.access = EdsAccess::ro;
      count.default_value = static_cast<std::int64_t>(n);
      count.default_text = std::to_string(n);
      count.line = s->line;
      o.entries.emplace(0, count);
      auto proto = entry(*s, index, 1, nullptr);
      if (!proto) return tl::unexpected(proto.error());
      for (std::uint64_t i = 1; i <= n; ++i) {
        EdsEntry e = *proto;
        e.sub = static_cast<std::uint8_t>(i);
        e.name = o.name + " " + std::to_string(i);
        o.entries.emplace(e.sub, std::move(e));
      }
      o.sub_number = static_cast<std::uint8_t>(n + 1);
      return o;
    }
    auto sn = s->keys.find("subnumber");
    if (sn == s->keys.end()) return fail(s->line, who + "an " + std::string(to_string(o.type)) + " needs SubNumber");
    std::uint64_t n;
    bool neg;
    if (!parse_magnitude(sn->second.value, n, neg) || neg || n < 1 || n > 255) {
      return fail(sn->second.line, who + "SubNumber '" + sn->second.value + "' is not 1..255");
    }
    o.sub_number = static_cast<std::uint8_t>(n);
    if (auto it2 = subs_.find(index); it2 != subs_.end()) {
      for (const auto& [sub, ss] : it2->second) {
        auto e = entry(*ss, index, sub, nullptr);
        if (!e) return tl::unexpected(e.error());
        o.entries.emplace(sub, std::move(*e));
      }
    }
    if (o.entries.size() != n) {
      return fail(sn->second.line, who + "SubNumber=" + std::to_string(n) + " but " + std::to_string(o.entries.size()) +
                                       " sub-index sections [" + s->name + "subN] are present");
    }
    auto sub0 = o.entries.find(0);
    if (sub0 == o.entries.end()) return fail(s->line, who + "has no sub-index 0 ([" + s->name + "sub0])");
    if (sub0->second.data_type != 0x0005) {
      return fail(sub0->second.line, "[" + s->name + "sub0] sub-index 0 must be UNSIGNED8 (0x0005)");
    }
    return o;
  }

  Status check_pdo_mappings(const Eds& eds) const {
    for (const auto& [index, o] : eds.objects) {
      const bool rpdo = index >= 0x1600 && index <= 0x17FF;
      const bool tpdo = index >= 0x1A00 && index <= 0x1BFF;
      if (!rpdo && !tpdo) continue;
      unsigned bits = 0;
      for (const auto& [sub, e] : o.entries) {
        if (sub == 0 || !e.default_value || *e.default_value == 0) continue;
        const auto m = static_cast<std::uint32_t>(*e.default_value);
        const auto mi = static_cast<std::uint16_t>(m >> 16);
        const auto ms = static_cast<std::uint8_t>((m >> 8) & 0xFF);
        const unsigned len = m & 0xFF;
        char what[64];
        std::snprintf(what, sizeof what, "[%04Xsub%X] mapping 0x%08X", index, sub, m);
        if (mi >= 0x0001 && mi <= 0x0007 && ms == 0) {  // dummy mapping of a data type
          bits += len;
          continue;
        }
        const EdsEntry* t = eds.find(mi, ms);
        if (!t) return fail(e.line, std::string(what) + " names " + hex4(mi) + ":" + std::to_string(ms) + ", which is not in this EDS");
        if (!t->pdo_mapping) {
          return fail(e.line, std::string(what) + " maps " + hex4(mi) + ":" + std::to_string(ms) +
                                  ", whose PDOMapping is 0 (line " + std::to_string(t->line) + ")");
        }
        if (data_type_bits(t->data_type) != len) {
          return fail(e.line, std::string(what) + ": " + std::to_string(len) + " bits, but " + hex4(mi) + ":" +
                                  std::to_string(ms) + " is " + std::string(data_type_name(t->data_type)));
        }
        if (rpdo ? !writable(t->access) : !readable(t->access)) {
          return fail(e.line, std::string(what) + ": " + hex4(mi) + " is " + std::string(to_string(t->access)) +
                                  (rpdo ? ", a receive PDO cannot write it" : ", a transmit PDO cannot read it"));
        }
        bits += len;
      }
      if (bits > 64) return fail(o.line, "[" + hex4(index).substr(2) + "] default mapping exceeds 64 bits");
    }
    return {};
  }

  std::string_view text_;
  std::string_view src_;
  std::map<std::string, Section> sections_;
  std::map<std::uint16_t, std::map<std::uint8_t, const Section*>> subs_;  // object sub-index sections
};

}  // namespace

std::string_view data_type_name(std::uint16_t type) noexcept {
  const TypeInfo* t = type_info(type);
  return t ? t->name : std::string_view();
}

unsigned data_type_bits(std::uint16_t type) noexcept {
  const TypeInfo* t = type_info(type);
  return t ? t->bits : 0;
}

const EdsObject* Eds::object(std::uint16_t index) const noexcept {
  auto it = objects.find(index);
  return it == objects.end() ? nullptr : &it->second;
}

const EdsEntry* Eds::find(std::uint16_t index, std::uint8_t sub) const noexcept {
  const EdsObject* o = object(index);
  if (!o) return nullptr;
  auto it = o->entries.find(sub);
  return it == o->entries.end() ? nullptr : &it->second;
}

Result<Eds> parse_eds(std::string_view text, std::string_view source) { return Parser(text, source).run(); }

Result<Eds> load_eds(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return error(path + ": cannot read the EDS file");
  std::ostringstream os;
  os << in.rdbuf();
  const std::string text = os.str();
  const auto slash = path.find_last_of('/');
  return parse_eds(text, slash == std::string::npos ? path : path.substr(slash + 1));
}

Status check_script(const Eds& eds, const SdoScript& script, NodeId node) {
  const std::string who = "node " + std::to_string(node) + ": ";
  for (const SdoWrite& w : script) {
    const EdsEntry* e = eds.find(w.index, w.sub);
    if (!e) {
      if (w.optional) continue;
      return error(eds.source + ": " + who + describe(w) + " is not in the node's dictionary (no such object in this EDS)");
    }
    const std::string at = eds.source + ":" + std::to_string(e->line) + ": ";
    if (!writable(e->access)) {
      return error(at + who + describe(w) + " is read-only (AccessType=" + std::string(to_string(e->access)) +
                   "): the configuration may not write it");
    }
    const unsigned bits = data_type_bits(e->data_type);
    if (bits != 0 && std::max(1u, bits / 8) != w.size) {
      return error(at + who + describe(w) + " is " + std::string(data_type_name(e->data_type)) + " (" +
                   std::to_string(std::max(1u, bits / 8)) + " bytes); the configuration writes " + std::to_string(w.size));
    }
    const TypeInfo* t = type_info(e->data_type);
    if (t && t->integer && (e->low || e->high)) {
      std::int64_t v = w.value;
      if (t->is_signed && w.size < 8) {
        const unsigned shift = 64 - 8u * w.size;
        v = static_cast<std::int64_t>(static_cast<std::uint64_t>(w.value) << shift) >> shift;  // sign-extend
      }
      if ((e->low && v < *e->low) || (e->high && v > *e->high)) {
        return error(at + who + describe(w) + " = " + std::to_string(v) + " is outside the object's range " +
                     (e->low ? std::to_string(*e->low) : std::string("..")) + ".." +
                     (e->high ? std::to_string(*e->high) : std::string("")));
      }
    }
    const bool rpdo = w.index >= 0x1600 && w.index <= 0x17FF;
    const bool tpdo = w.index >= 0x1A00 && w.index <= 0x1BFF;
    if ((rpdo || tpdo) && w.sub >= 1 && w.value != 0) {
      const auto mi = static_cast<std::uint16_t>(w.value >> 16);
      const auto ms = static_cast<std::uint8_t>((w.value >> 8) & 0xFF);
      const unsigned len = w.value & 0xFF;
      char m[24];
      std::snprintf(m, sizeof m, "0x%04X:%02X", mi, ms);
      const EdsEntry* t2 = eds.find(mi, ms);
      if (!t2) return error(eds.source + ": " + who + describe(w) + " maps " + m + ", which is not in the node's dictionary");
      const std::string at2 = eds.source + ":" + std::to_string(t2->line) + ": ";
      if (!t2->pdo_mapping) return error(at2 + who + describe(w) + " maps " + m + ", which may not be mapped (PDOMapping=0)");
      if (data_type_bits(t2->data_type) != len) {
        return error(at2 + who + describe(w) + " maps " + std::to_string(len) + " bits of " + m + ", which is " +
                     std::string(data_type_name(t2->data_type)));
      }
      if (rpdo ? !writable(t2->access) : !readable(t2->access)) {
        return error(at2 + who + describe(w) + " maps " + m + " (" + std::string(to_string(t2->access)) + ") into a " +
                     (rpdo ? "receive" : "transmit") + " PDO");
      }
    }
  }
  return {};
}

}  // namespace rehab::canopen
