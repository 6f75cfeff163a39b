#pragma once
// What the mesh readers (read_off.cpp, read_ply.cpp, read_obj.cpp, read_stl.cpp) share: messages
// that name the file and line, tokenising, numbers checked as the file wrote them, and the
// builder that fans polygons into triangles and drops degenerate and duplicate ones.
//
// The readers are gonio's own rather than OpenMesh's: those allocate whatever a header declares,
// loop at the end of a file, read coordinates as float, drop (and so renumber) vertices and faces
// they cannot parse, and print to stderr. These walk every byte once, check the declared counts
// against the file's size before reserving anything, and stop at the first malformed line with
// its number, so any file is refused or read in time and memory proportional to its size.

#include <Eigen/Core>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "gonio/geometry/mesh.h"

namespace gonio::geometry::detail {

// Corners whose faces meet at less than this share a normal.
inline constexpr double kCreaseAngle = 60.0 * std::numbers::pi / 180.0;
// Largest coordinate magnitude accepted, in the file's unit: far beyond any object on a
// turntable, and small enough that products of coordinate differences (areas, cross products
// of cross products) stay finite in double precision.
inline constexpr double kMaxCoordinate = 1e12;
inline constexpr const char* kMaxCoordinateText = "1e12";

inline std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

// Names the file in every message, then the line (text) or byte offset (binary) and element.
class Source {
 public:
  explicit Source(const std::filesystem::path& path) : name_("mesh '" + path.string() + "'") {}
  [[noreturn]] void fail(const std::string& what) const { throw MeshError(name_ + ": " + what); }
  [[noreturn]] void fail_line(std::size_t line, const std::string& what) const {
    fail("line " + std::to_string(line) + ": " + what);
  }
  [[noreturn]] void fail_byte(std::size_t offset, const std::string& what) const {
    fail("byte " + std::to_string(offset) + ": " + what);
  }

 private:
  std::string name_;
};

// Lines of a text, numbered from 1.
class Lines {
 public:
  explicit Lines(std::string_view text, std::size_t start = 0, std::size_t number = 0)
      : text_(text), pos_(start), number_(number) {}
  // The next line without its line ending; false at the end of the text.
  bool next(std::string_view& line) {
    if (pos_ >= text_.size()) return false;
    const std::size_t end = text_.find('\n', pos_);
    const std::size_t stop = end == std::string_view::npos ? text_.size() : end;
    line = text_.substr(pos_, stop - pos_);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    pos_ = end == std::string_view::npos ? text_.size() : end + 1;
    ++number_;
    return true;
  }
  std::size_t number() const { return number_; }  // of the line last returned
  std::size_t offset() const { return pos_; }     // where the next line starts

 private:
  std::string_view text_;
  std::size_t pos_;
  std::size_t number_;
};

inline bool is_blank(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v';
}

inline void split(std::string_view line, std::vector<std::string_view>& tokens) {
  tokens.clear();
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && is_blank(line[i])) ++i;
    if (i == line.size()) break;
    std::size_t j = i;
    while (j < line.size() && !is_blank(line[j])) ++j;
    tokens.push_back(line.substr(i, j - i));
    i = j;
  }
}

inline std::string shown_token(std::string_view s) {
  constexpr std::size_t kMax = 40;
  std::string out;
  out.reserve(kMax + 5);
  out.push_back('\'');
  out.append(s.substr(0, kMax));
  out.append(s.size() > kMax ? "...'" : "'");
  return out;
}

// The whole token as a number; "nan" and "inf" parse (callers decide), words do not.
inline std::optional<double> to_double(std::string_view s) {
  if (s.size() > 1 && s[0] == '+' && s[1] != '-' && s[1] != '+') s.remove_prefix(1);
  double v = 0.0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (end != s.data() + s.size() || s.empty()) return std::nullopt;
  if (ec == std::errc::result_out_of_range) return std::strtod(std::string(s).c_str(), nullptr);
  if (ec != std::errc()) return std::nullopt;
  return v;
}

inline std::optional<std::int64_t> to_integer(std::string_view s) {
  if (s.size() > 1 && s[0] == '+' && s[1] != '-' && s[1] != '+') s.remove_prefix(1);
  std::int64_t v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || end != s.data() + s.size() || s.empty()) return std::nullopt;
  return v;
}

// Why a coordinate is refused ("" when it is fine); `shown` is how the file wrote it.
inline std::string coordinate_problem(double v, const std::string& shown) {
  if (std::isnan(v)) return "coordinate " + shown + " is not a number";
  if (std::isinf(v) && lower(shown).find("inf") != std::string::npos) return "coordinate " + shown + " is infinite";
  if (!(std::abs(v) <= kMaxCoordinate))
    return "coordinate " + shown + " is out of range (a coordinate may be at most " + kMaxCoordinateText +
           " in magnitude)";
  return {};
}

inline std::string shown(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// Reads a coordinate token; "" or why it is refused.
inline std::string read_coordinate(std::string_view token, double& out) {
  const auto v = to_double(token);
  if (!v) return "coordinate " + shown_token(token) + " is not a number";
  out = *v;
  return coordinate_problem(*v, shown_token(token));
}

inline std::string plural(std::uint64_t n, const std::string& what) {
  if (n == 1) return "1 " + what;
  if (what.ends_with("vertex")) return std::to_string(n) + " " + what.substr(0, what.size() - 2) + "ices";
  return std::to_string(n) + " " + what + "s";
}

// The mesh as read: polygons fanned into triangles, a UV per corner while every corner has one.
class Builder {
 public:
  Mesh mesh;
  std::vector<Eigen::Vector2d> vertex_uvs;  // per vertex, when the format stores them so

  // Corners `idx` (vertex indices, already checked), with UVs `uv` (n of them) or none.
  void add_face(const std::vector<int>& idx, const Eigen::Vector2d* uv) {
    if (!uv) {
      face_uvs_ = false;
      mesh.corner_uvs.clear();
    }
    for (std::size_t i = 1; i + 1 < idx.size(); ++i) {
      mesh.triangles.push_back({idx[0], idx[i], idx[i + 1]});
      if (face_uvs_) {
        mesh.corner_uvs.push_back(uv[0]);
        mesh.corner_uvs.push_back(uv[i]);
        mesh.corner_uvs.push_back(uv[i + 1]);
      }
    }
  }
  // Faces without UVs of their own take the vertices' UVs (all of them, or none).
  void add_face_with_vertex_uvs(const std::vector<int>& idx) {
    face_uvs_ = false;
    mesh.corner_uvs.clear();
    for (std::size_t i = 1; i + 1 < idx.size(); ++i) mesh.triangles.push_back({idx[0], idx[i], idx[i + 1]});
  }
  void use_vertex_uvs() {
    mesh.corner_uvs.clear();
    if (vertex_uvs.size() != mesh.positions.size()) return;
    mesh.corner_uvs.reserve(3 * mesh.triangles.size());
    for (const auto& t : mesh.triangles)
      for (int v : t) mesh.corner_uvs.push_back(vertex_uvs[v]);
  }

 private:
  bool face_uvs_ = true;
};

inline std::uint64_t mix(std::uint64_t h) {  // splitmix64's finaliser
  h = (h ^ (h >> 30)) * 0xbf58476d1ce4e5b9ull;
  h = (h ^ (h >> 27)) * 0x94d049bb133111ebull;
  return h ^ (h >> 31);
}

inline std::uint64_t position_hash(const Eigen::Vector3d& p) {
  std::uint64_t h = 0;
  for (int k = 0; k < 3; ++k) h = mix(h ^ std::bit_cast<std::uint64_t>(p[k] + 0.0));  // -0 as +0
  return h;
}

// For each of n items, the first item equal to it: an open-addressing table of item numbers,
// one flat allocation, expected linear time.
template <typename Hash, typename Equal>
inline std::vector<int> first_equal(std::size_t n, Hash hash, Equal equal) {
  std::size_t capacity = 16;
  while (capacity < 2 * n) capacity *= 2;
  std::vector<int> slot(capacity, -1), first(n);
  for (std::size_t i = 0; i < n; ++i) {
    std::size_t h = hash(i) & (capacity - 1);
    while (slot[h] >= 0 && !equal(static_cast<std::size_t>(slot[h]), i)) h = (h + 1) & (capacity - 1);
    if (slot[h] < 0) slot[h] = static_cast<int>(i);
    first[i] = slot[h];
  }
  return first;
}

// Drops degenerate and duplicate triangles (counting both) and returns the mesh; throws
// MeshError where nothing is left.
Mesh finish(Builder&& b, const Source& src);
// The declared counts need at least `need` bytes where `have` are left: refuse before reserving.
void check_room(const Source& src, double need, std::size_t have, std::uint64_t vertices, std::uint64_t faces);
void check_index_range(const Source& src, std::uint64_t vertices);

// Scalar types of binary PLY, and of binary STL's fields.
enum class PlyType : std::uint8_t { int8, uint8, int16, uint16, int32, uint32, float32, float64 };

inline std::size_t ply_size(PlyType t) {
  switch (t) {
    case PlyType::int8:
    case PlyType::uint8:
      return 1;
    case PlyType::int16:
    case PlyType::uint16:
      return 2;
    case PlyType::int32:
    case PlyType::uint32:
    case PlyType::float32:
      return 4;
    case PlyType::float64:
      return 8;
  }
  return 0;
}

// Reads binary PLY scalars, refusing to read past the end.
class BinaryCursor {
 public:
  BinaryCursor(std::string_view text, std::size_t start, bool big_endian)
      : text_(text), pos_(start), swap_(big_endian != (std::endian::native == std::endian::big)) {}
  std::size_t offset() const { return pos_; }
  std::size_t left() const { return text_.size() - pos_; }
  bool read(PlyType t, double& out) {
    const std::size_t n = ply_size(t);
    if (left() < n) return false;
    unsigned char b[8];
    std::memcpy(b, text_.data() + pos_, n);
    if (swap_) std::reverse(b, b + n);
    pos_ += n;
    switch (t) {
      case PlyType::int8:
        out = static_cast<std::int8_t>(b[0]);
        break;
      case PlyType::uint8:
        out = b[0];
        break;
      case PlyType::int16:
        out = load<std::int16_t>(b);
        break;
      case PlyType::uint16:
        out = load<std::uint16_t>(b);
        break;
      case PlyType::int32:
        out = load<std::int32_t>(b);
        break;
      case PlyType::uint32:
        out = load<std::uint32_t>(b);
        break;
      case PlyType::float32:
        out = load<float>(b);
        break;
      case PlyType::float64:
        out = load<double>(b);
        break;
    }
    return true;
  }
  void skip(std::size_t n) { pos_ += n; }

 private:
  template <typename T>
  static T load(const unsigned char* b) {
    T v;
    std::memcpy(&v, b, sizeof v);
    return v;
  }
  std::string_view text_;
  std::size_t pos_;
  bool swap_;
};

// The readers, one a format: the text is the whole file.
Mesh read_off(std::string_view text, const Source& src);
Mesh read_ply(std::string_view text, const Source& src);
Mesh read_obj(std::string_view text, const Source& src);
Mesh read_stl(std::string_view text, const Source& src);

}  // namespace gonio::geometry::detail
