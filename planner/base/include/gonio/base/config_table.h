#pragma once
// Strict reading of TOML configuration: every key is read through a Table, which checks its
// type and range and says, for anything wrong, the file, the line and the key; keys that were
// never read are reported as unknown. For the rig file and every other file gonio reads.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <toml++/toml.h>

#include "gonio/base/errors.h"
#include "gonio/base/names.h"

namespace gonio::base::config {

// "file:line: description" of a TOML syntax error.
inline std::string describe(const toml::parse_error& e, const std::string& file) {
  std::ostringstream s;
  s << file << ":" << e.source().begin.line << ": " << e.description();
  return s.str();
}

// ConfigError "file:line: invalid UTF-8 ..." for the first byte of `text` that does not begin a
// well-formed UTF-8 character (RFC 3629: no overlong forms, no surrogates, nothing beyond
// U+10FFFF). toml++ finds these too, but reports one that begins a line on the line before.
inline void check_utf8(const std::string& text, const std::string& file) {
  int line = 1;
  std::size_t line_start = 0;
  for (std::size_t i = 0; i < text.size();) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c < 0x80) {
      if (c == '\n') {
        ++line;
        line_start = i + 1;
      }
      ++i;
      continue;
    }
    // The sequence's length, and the range its second byte must lie in.
    std::size_t n = 0;
    unsigned lo = 0x80, hi = 0xBF;
    if (c >= 0xC2 && c <= 0xDF)
      n = 2;
    else if (c >= 0xE0 && c <= 0xEF)
      n = 3, lo = c == 0xE0 ? 0xA0 : 0x80, hi = c == 0xED ? 0x9F : 0xBF;
    else if (c >= 0xF0 && c <= 0xF4)
      n = 4, lo = c == 0xF0 ? 0x90 : 0x80, hi = c == 0xF4 ? 0x8F : 0xBF;
    bool ok = n > 0 && i + n <= text.size();
    for (std::size_t k = 1; ok && k < n; ++k) {
      const auto b = static_cast<unsigned char>(text[i + k]);
      ok = k == 1 ? b >= lo && b <= hi : b >= 0x80 && b <= 0xBF;
    }
    if (!ok) {
      std::ostringstream s;
      s << file << ":" << line << ": invalid UTF-8: byte 0x" << std::hex << std::uppercase << static_cast<unsigned>(c)
        << std::dec << " at column " << i - line_start + 1
        << (n > 0 && i + n > text.size() ? " begins a character the file ends inside"
                                         : " does not begin a valid character");
      throw ConfigError(s.str());
    }
    i += n;
  }
}

// The document of `text`, or ConfigError "file:line: what is wrong".
inline toml::table parse(const std::string& text, const std::string& file) {
  check_utf8(text, file);
  try {
    return toml::parse(text, file);
  } catch (const toml::parse_error& e) {
    throw ConfigError(describe(e, file));
  }
}

// The whole of a configuration file; ConfigError "cannot read the `what` 'path'".
inline std::string read_file(const std::filesystem::path& path, const std::string& what) {
  std::ifstream in(path);
  if (!in) throw ConfigError("cannot read the " + what + " '" + path.string() + "'");
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// Reads keys of one table, remembers which were read, and reports the rest as unknown.
class Table {
 public:
  Table(const toml::table& t, std::string path, std::string file)
      : t_(t), path_(std::move(path)), file_(std::move(file)) {}

  [[noreturn]] void fail(const toml::node* at, const std::string& key, const std::string& why) const {
    std::ostringstream s;
    s << file_;
    const auto& src = at ? at->source() : t_.source();
    if (src.begin.line) s << ":" << src.begin.line;
    s << ": " << path(key) << ": " << why;
    throw ConfigError(s.str());
  }

  const std::string& file() const { return file_; }
  // How messages name `key` of this table: "sim.scene.key".
  std::string path(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

  const toml::node* find(const std::string& key) {
    used_.insert(key);
    return t_.get(key);
  }

  // The table at `key`, or an empty one where there is none (its keys read as their defaults);
  // a value that is not a table is refused. Its messages name `path.key`.
  Table subtable(const std::string& key) {
    static const toml::table empty;
    const toml::node* n = find(key);
    if (n && !n->is_table()) fail(n, key, "must be a table");
    return Table(n ? *n->as_table() : empty, path(key), file_);
  }
  bool has(const std::string& key) const { return t_.contains(key); }

  double number(const std::string& key, double fallback, double lo, double hi, bool required = false) {
    const toml::node* n = find(key);
    if (!n) {
      if (required) fail(nullptr, key, "missing");
      return fallback;
    }
    double v;
    if (auto i = n->value<std::int64_t>(); i && n->is_integer()) {
      v = static_cast<double>(*i);
    } else if (auto d = n->value<double>(); d && n->is_floating_point()) {
      v = *d;
    } else {
      fail(n, key, "must be a number");
    }
    if (!std::isfinite(v) || v < lo || v > hi) {
      std::ostringstream s;
      s << v << " is out of range [" << lo << ", " << hi << "]";
      fail(n, key, s.str());
    }
    return v;
  }

  int integer(const std::string& key, int fallback, int lo, int hi) {
    const toml::node* n = find(key);
    if (!n) return fallback;
    if (!n->is_integer()) fail(n, key, "must be an integer");
    const auto v = *n->value<std::int64_t>();
    if (v < lo || v > hi)
      fail(n, key, std::to_string(v) + " is out of range [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
    return static_cast<int>(v);
  }

  std::string text(const std::string& key, const std::string& fallback, bool required = false) {
    const toml::node* n = find(key);
    if (!n) {
      if (required) fail(nullptr, key, "missing");
      return fallback;
    }
    if (!n->is_string()) fail(n, key, "must be a string");
    std::string v = *n->value<std::string>();
    // No configuration value means a control character; a path with one cannot even be opened.
    if (std::any_of(v.begin(), v.end(), [](char c) { return static_cast<unsigned char>(c) < 0x20 || c == 0x7f; }))
      fail(n, key, "'" + visible(v) + "' holds a control character");
    return v;
  }

  std::vector<double> numbers(const std::string& key, std::vector<double> fallback, double lo, double hi) {
    const toml::node* n = find(key);
    if (!n) return fallback;
    if (!n->is_array()) fail(n, key, "must be an array of numbers");
    std::vector<double> out;
    for (const auto& e : *n->as_array()) {
      double v;
      if (e.is_integer())
        v = static_cast<double>(*e.value<std::int64_t>());
      else if (e.is_floating_point())
        v = *e.value<double>();
      else
        fail(&e, key, "must be an array of numbers");
      if (!std::isfinite(v) || v < lo || v > hi) fail(&e, key, "holds a value out of range");
      out.push_back(v);
    }
    return out;
  }

  // Three numbers (x, y, z), each in [lo, hi]; the fallback where the key is absent.
  std::array<double, 3> triple(const std::string& key, std::array<double, 3> fallback, double lo, double hi) {
    const toml::node* n = find(key);
    if (!n) return fallback;
    const std::vector<double> v = numbers(key, {}, lo, hi);
    if (v.size() != 3) fail(n, key, "takes x, y, z");
    return {v[0], v[1], v[2]};
  }

  std::vector<std::uint8_t> bytes(const std::string& key) {
    std::vector<std::uint8_t> out;
    for (double v : numbers(key, {}, 0, 255)) out.push_back(static_cast<std::uint8_t>(v));
    return out;
  }

  bool flag(const std::string& key, bool fallback) {
    const toml::node* n = find(key);
    if (!n) return fallback;
    if (!n->is_boolean()) fail(n, key, "must be true or false");
    return *n->value<bool>();
  }

  // An enum by its name (names.h); a name it does not have is refused naming the choices.
  template <class E>
  E choice(const std::string& key, E fallback) {
    const std::string name = text(key, std::string(enum_name(fallback)));
    try {
      return parse_enum<E>(name);
    } catch (const std::invalid_argument& e) {
      fail(find(key), key, e.what());
    }
  }

  // Throws for the first key that was never read.
  void no_unknown_keys() const {
    for (const auto& [k, v] : t_)
      if (!used_.count(std::string(k.str()))) fail(&v, std::string(k.str()), "unknown key");
  }

 private:
  const toml::table& t_;
  std::string path_;
  std::string file_;
  std::set<std::string> used_;
};

}  // namespace gonio::base::config
