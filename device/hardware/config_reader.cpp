#include "device/hardware/config_reader.hpp"

#include <cmath>
#include <sstream>

#include <toml++/toml.h>

#include "device/core/document_limits.hpp"

namespace rehab::hardware {

struct ConfigFile::Root {
  toml::table table;
};

namespace {
std::string fmt(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}
const toml::table* as_table(const void* p) { return static_cast<const toml::table*>(p); }
const toml::node* as_node(const void* p) { return static_cast<const toml::node*>(p); }
}  // namespace

Result<std::unique_ptr<ConfigFile>> ConfigFile::open(const std::string& path) {
  if (path.empty()) {
    std::unique_ptr<ConfigFile> f(new ConfigFile());
    f->path_ = "<defaults>";
    f->root_ = std::make_unique<Root>();
    return f;
  }
  auto text = doc::read_file(path, doc::kConfigFile.max_bytes, "configuration file");
  if (!text) return tl::unexpected(text.error());
  return parse(*text, path);
}

Result<std::unique_ptr<ConfigFile>> ConfigFile::parse(const std::string& text, const std::string& name) {
  std::unique_ptr<ConfigFile> f(new ConfigFile());
  f->path_ = name;
  f->root_ = std::make_unique<Root>();
  // Limits before toml++: its tables are built and destroyed by recursion.
  if (auto lim = doc::check_toml(text, doc::kConfigFile); !lim) return error(name + ": " + lim.error().describe());
  try {
    f->root_->table = toml::parse(text, name);
  } catch (const toml::parse_error& e) {
    std::ostringstream o;
    o << name << ":" << e.source().begin.line << ": " << e.description();
    return error(o.str());
  }
  return f;
}

ConfigFile::~ConfigFile() = default;

ConfigSection ConfigFile::section(const std::string& dotted) {
  known_tables_.insert(dotted);
  const toml::table* t = &root_->table;
  std::size_t pos = 0;
  while (t != nullptr && pos <= dotted.size()) {
    const auto dot = dotted.find('.', pos);
    const std::string part = dotted.substr(pos, dot == std::string::npos ? std::string::npos : dot - pos);
    const toml::node* n = t->get(part);
    if (n == nullptr) {
      t = nullptr;
      break;
    }
    if (!n->is_table()) {
      record_error(path_ + ": '" + dotted + "' must be a table");
      t = nullptr;
      break;
    }
    t = n->as_table();
    if (dot == std::string::npos) break;
    pos = dot + 1;
  }
  return ConfigSection(this, t, dotted);
}

void ConfigFile::allow_table(const std::string& dotted) { allowed_tables_.insert(dotted); }

Status ConfigFile::finish() {
  if (!first_error_.empty()) return error(first_error_);
  std::string unknown;
  auto is_container = [&](const std::string& full) {
    for (const auto& kt : known_tables_)
      if (kt.size() > full.size() && kt.compare(0, full.size(), full) == 0 && kt[full.size()] == '.')
        return true;
    return false;
  };
  auto walk = [&](auto&& self, const toml::table& t, const std::string& prefix) -> void {
    for (auto&& [k, v] : t) {
      if (!unknown.empty()) return;
      const std::string key(k.str());
      const std::string full = prefix.empty() ? key : prefix + "." + key;
      if (v.is_table()) {
        if (allowed_tables_.count(full) != 0) continue;  // read wholesale by someone else
        if (known_tables_.count(full) == 0 && !is_container(full)) {
          unknown = path_ + ": unknown table [" + full + "]";
          return;
        }
        self(self, *v.as_table(), full);
      } else if (read_keys_.count(full) == 0) {
        unknown = path_ + ": unknown key '" + key + "'" + (prefix.empty() ? "" : " in [" + prefix + "]");
        return;
      }
    }
  };
  walk(walk, root_->table, "");
  if (!unknown.empty()) return error(unknown);
  return {};
}

const void* ConfigSection::get(std::string_view key) {
  file_->read_keys_.insert(name_ + "." + std::string(key));
  if (table_ == nullptr) return nullptr;
  return as_table(table_)->get(key);
}

bool ConfigSection::has(std::string_view key) const {
  return table_ != nullptr && as_table(table_)->get(key) != nullptr;
}

void ConfigSection::bad(std::string_view key, const std::string& what) {
  file_->record_error(file_->path_ + ": [" + name_ + "] " + std::string(key) + " " + what);
}

double ConfigSection::number(std::string_view key, double def, double lo, double hi) {
  const toml::node* n = as_node(get(key));
  if (n == nullptr) return def;
  double v;
  if (auto d = n->value_exact<double>()) {
    v = *d;
  } else if (auto i = n->value_exact<int64_t>()) {
    v = static_cast<double>(*i);
  } else {
    bad(key, "must be a number");
    return def;
  }
  if (!std::isfinite(v) || v < lo || v > hi) {
    bad(key, "= " + fmt(v) + " is outside [" + fmt(lo) + ", " + fmt(hi) + "]");
    return def;
  }
  return v;
}

std::uint64_t ConfigSection::integer(std::string_view key, std::uint64_t def, std::uint64_t lo,
                                     std::uint64_t hi) {
  const toml::node* n = as_node(get(key));
  if (n == nullptr) return def;
  auto i = n->value_exact<int64_t>();
  if (!i) {
    bad(key, "must be an integer");
    return def;
  }
  if (*i < 0 || static_cast<std::uint64_t>(*i) < lo || static_cast<std::uint64_t>(*i) > hi) {
    bad(key, "= " + std::to_string(*i) + " is outside [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
    return def;
  }
  return static_cast<std::uint64_t>(*i);
}

bool ConfigSection::boolean(std::string_view key, bool def) {
  const toml::node* n = as_node(get(key));
  if (n == nullptr) return def;
  auto b = n->value_exact<bool>();
  if (!b) {
    bad(key, "must be true or false");
    return def;
  }
  return *b;
}

std::string ConfigSection::string(std::string_view key, const std::string& def) {
  const toml::node* n = as_node(get(key));
  if (n == nullptr) return def;
  auto s = n->value_exact<std::string>();
  if (!s) {
    bad(key, "must be a string");
    return def;
  }
  return *s;
}

std::string ConfigSection::choice(std::string_view key, const std::string& def,
                                  const std::vector<std::string>& choices) {
  const std::string s = string(key, def);
  for (const auto& c : choices)
    if (c == s) return s;
  std::string list;
  for (const auto& c : choices) list += (list.empty() ? "" : ", ") + c;
  bad(key, "= \"" + s + "\" is not one of " + list);
  return def;
}

std::array<double, 3> ConfigSection::triple(std::string_view key, const std::array<double, 3>& def,
                                            double lo, double hi) {
  const toml::node* n = as_node(get(key));
  if (n == nullptr) return def;
  const toml::array* a = n->as_array();
  if (a == nullptr || a->size() != 3) {
    bad(key, "must be an array of 3 numbers");
    return def;
  }
  std::array<double, 3> out{};
  for (std::size_t i = 0; i < 3; ++i) {
    const toml::node& e = *a->get(i);
    double v;
    if (auto d = e.value_exact<double>()) {
      v = *d;
    } else if (auto iv = e.value_exact<int64_t>()) {
      v = static_cast<double>(*iv);
    } else {
      bad(key, "must be an array of 3 numbers");
      return def;
    }
    if (!std::isfinite(v) || v < lo || v > hi) {
      bad(key, "[" + std::to_string(i) + "] = " + fmt(v) + " is outside [" + fmt(lo) + ", " + fmt(hi) + "]");
      return def;
    }
    out[i] = v;
  }
  return out;
}

}  // namespace rehab::hardware
