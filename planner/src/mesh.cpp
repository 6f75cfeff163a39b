#include "gonio/planner/mesh.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <optional>
#include <sstream>

// The readers are gonio's own rather than OpenMesh's: those allocate whatever a header declares,
// loop at the end of a file, read coordinates as float, drop (and so renumber) vertices and faces
// they cannot parse, and print to stderr. These walk every byte once, check the declared counts
// against the file's size before reserving anything, and stop at the first malformed line with
// its number, so any file is refused or read in time and memory proportional to its size.

namespace gonio::planner {

namespace {

constexpr double kCreaseAngle = 60.0 * std::numbers::pi / 180.0;
// Largest coordinate magnitude accepted, in the file's unit: far beyond any object on a
// turntable, and small enough that products of coordinate differences (areas, cross products
// of cross products) stay finite in double precision.
constexpr double kMaxCoordinate = 1e12;
constexpr const char* kMaxCoordinateText = "1e12";

std::string lower(std::string s) {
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

bool is_blank(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v';
}

void split(std::string_view line, std::vector<std::string_view>& tokens) {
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

std::string shown_token(std::string_view s) {
  constexpr std::size_t kMax = 40;
  std::string out;
  out.reserve(kMax + 5);
  out.push_back('\'');
  out.append(s.substr(0, kMax));
  out.append(s.size() > kMax ? "...'" : "'");
  return out;
}

// The whole token as a number; "nan" and "inf" parse (callers decide), words do not.
std::optional<double> to_double(std::string_view s) {
  if (s.size() > 1 && s[0] == '+' && s[1] != '-' && s[1] != '+') s.remove_prefix(1);
  double v = 0.0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (end != s.data() + s.size() || s.empty()) return std::nullopt;
  if (ec == std::errc::result_out_of_range) return std::strtod(std::string(s).c_str(), nullptr);
  if (ec != std::errc()) return std::nullopt;
  return v;
}

std::optional<std::int64_t> to_integer(std::string_view s) {
  if (s.size() > 1 && s[0] == '+' && s[1] != '-' && s[1] != '+') s.remove_prefix(1);
  std::int64_t v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || end != s.data() + s.size() || s.empty()) return std::nullopt;
  return v;
}

// Why a coordinate is refused ("" when it is fine); `shown` is how the file wrote it.
std::string coordinate_problem(double v, const std::string& shown) {
  if (std::isnan(v)) return "coordinate " + shown + " is not a number";
  if (std::isinf(v) && lower(shown).find("inf") != std::string::npos) return "coordinate " + shown + " is infinite";
  if (!(std::abs(v) <= kMaxCoordinate))
    return "coordinate " + shown + " is out of range (a coordinate may be at most " + kMaxCoordinateText +
           " in magnitude)";
  return {};
}

std::string shown(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// Reads a coordinate token; "" or why it is refused.
std::string read_coordinate(std::string_view token, double& out) {
  const auto v = to_double(token);
  if (!v) return "coordinate " + shown_token(token) + " is not a number";
  out = *v;
  return coordinate_problem(*v, shown_token(token));
}

std::string plural(std::uint64_t n, const std::string& what) {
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

std::uint64_t mix(std::uint64_t h) {  // splitmix64's finaliser
  h = (h ^ (h >> 30)) * 0xbf58476d1ce4e5b9ull;
  h = (h ^ (h >> 27)) * 0x94d049bb133111ebull;
  return h ^ (h >> 31);
}

std::uint64_t position_hash(const Eigen::Vector3d& p) {
  std::uint64_t h = 0;
  for (int k = 0; k < 3; ++k) h = mix(h ^ std::bit_cast<std::uint64_t>(p[k] + 0.0));  // -0 as +0
  return h;
}

// For each of n items, the first item equal to it: an open-addressing table of item numbers,
// one flat allocation, expected linear time.
template <typename Hash, typename Equal>
std::vector<int> first_equal(std::size_t n, Hash hash, Equal equal) {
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

// Drops triangles with (numerically) zero area, then those repeating an earlier triangle's
// corner positions in the same cyclic order (the opposite order is the other side of a sheet
// and stays), with their corner data; counts both.
void drop_degenerate_and_duplicate(Mesh& m) {
  const double scale = [&] {
    Eigen::Vector3d lo = m.positions[0], hi = m.positions[0];
    for (const auto& p : m.positions) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    return (hi - lo).squaredNorm();
  }();
  // Vertices at one position share one id, so duplicates are found whatever their indices.
  const std::vector<int> position_id = first_equal(
      m.positions.size(), [&](std::size_t v) { return position_hash(m.positions[v]); },
      [&](std::size_t a, std::size_t b) { return m.positions[a] == m.positions[b]; });
  std::vector<std::array<int, 3>> keys;  // of the triangles with an area, smallest id first
  std::vector<std::uint32_t> kept;
  keys.reserve(m.triangles.size());
  kept.reserve(m.triangles.size());
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    const auto& tri = m.triangles[t];
    const Eigen::Vector3d n =
        (m.positions[tri[1]] - m.positions[tri[0]]).cross(m.positions[tri[2]] - m.positions[tri[0]]);
    if (!(n.norm() > 1e-14 * scale)) {
      ++m.degenerate_triangles;
      continue;
    }
    std::array<int, 3> key{position_id[tri[0]], position_id[tri[1]], position_id[tri[2]]};
    std::rotate(key.begin(), std::min_element(key.begin(), key.end()), key.end());
    keys.push_back(key);
    kept.push_back(static_cast<std::uint32_t>(t));
  }
  const std::vector<int> first = first_equal(
      keys.size(),
      [&](std::size_t i) {
        return mix(
            mix(static_cast<std::uint32_t>(keys[i][0]) | std::uint64_t(static_cast<std::uint32_t>(keys[i][1])) << 32) ^
            static_cast<std::uint32_t>(keys[i][2]));
      },
      [&](std::size_t a, std::size_t b) { return keys[a] == keys[b]; });
  std::vector<std::array<int, 3>> tris;
  std::vector<Eigen::Vector2d> uvs;
  tris.reserve(keys.size());
  for (std::size_t i = 0; i < keys.size(); ++i) {
    if (first[i] != static_cast<int>(i)) {
      ++m.duplicate_triangles;
      continue;
    }
    const std::size_t t = kept[i];
    tris.push_back(m.triangles[t]);
    if (m.has_uvs())
      for (int c = 0; c < 3; ++c) uvs.push_back(m.corner_uvs[3 * t + c]);
  }
  m.triangles = std::move(tris);
  m.corner_uvs = std::move(uvs);
}

Mesh finish(Builder&& b, const Source& src) {
  Mesh m = std::move(b.mesh);
  if (m.triangles.empty()) src.fail("the file has no faces");
  drop_degenerate_and_duplicate(m);
  // Texture coordinates that are all alike or not finite are no texture coordinates.
  if (m.has_uvs() && (std::all_of(m.corner_uvs.begin(), m.corner_uvs.end(),
                                  [&](const Eigen::Vector2d& uv) { return uv == m.corner_uvs[0]; }) ||
                      !std::all_of(m.corner_uvs.begin(), m.corner_uvs.end(),
                                   [](const Eigen::Vector2d& uv) { return uv.allFinite(); })))
    m.corner_uvs.clear();
  if (m.triangles.empty()) src.fail("every triangle has zero area");
  compute_corner_normals(m, kCreaseAngle);
  return m;
}

// The declared counts need at least `need` bytes where `have` are left: refuse before reserving.
void check_room(const Source& src, double need, std::size_t have, std::uint64_t vertices, std::uint64_t faces) {
  if (need <= static_cast<double>(have)) return;
  const std::string declared = "the header declares " + plural(vertices, "vertex") + " and " + plural(faces, "face");
  if (have == 0) src.fail(declared + ", but the file ends after its header");
  char bytes[64];
  std::snprintf(bytes, sizeof bytes, "%.0f", need);  // may exceed any integer type
  src.fail(declared + ", which take at least " + bytes + " bytes, but only " + std::to_string(have) +
           " follow the header");
}

void check_index_range(const Source& src, std::uint64_t vertices) {
  if (vertices > static_cast<std::uint64_t>(std::numeric_limits<int>::max()))
    src.fail("the header declares " + std::to_string(vertices) + " vertices, more than gonio can index");
}

// ---------------------------------------------------------------------------------------------
// OFF: [ST][C][N]OFF, then "vertices faces [edges]", vertex lines "x y z [normal] [colour] [u v]",
// face lines "n i0 ... i(n-1) [colour]"; vertices numbered from 0; '#' starts a comment.

Mesh read_off(std::string_view text, const Source& src) {
  Lines lines(text);
  std::string_view line;
  std::vector<std::string_view> tok;
  auto next = [&] {
    while (lines.next(line)) {
      if (const auto hash = line.find('#'); hash != std::string_view::npos) line = line.substr(0, hash);
      split(line, tok);
      if (!tok.empty()) return true;
    }
    return false;
  };
  if (!next()) src.fail("the file holds nothing but blanks and comments");
  std::string_view kw = tok[0];
  bool texcoords = false, normals = false;
  if (kw.starts_with("ST")) {
    texcoords = true;
    kw.remove_prefix(2);
  }
  if (kw.starts_with("C")) kw.remove_prefix(1);
  if (kw.starts_with("N")) {
    normals = true;
    kw.remove_prefix(1);
  }
  if (kw.starts_with("4") || kw.starts_with("n"))
    src.fail_line(lines.number(), "OFF of other than 3 dimensions (" + shown_token(tok[0]) + ") is not supported");
  if (kw != "OFF")
    src.fail_line(lines.number(), shown_token(tok[0]) + " is not an OFF header (OFF, COFF, NOFF, STOFF)");
  if (tok.size() > 1 && tok[1] == "BINARY")
    src.fail_line(lines.number(), "binary OFF is not supported (convert the mesh to binary PLY)");
  std::size_t first = 1;  // counts on the keyword's line, or on the next
  if (tok.size() == 1) {
    if (!next()) src.fail("the file ends before the header's vertex and face counts");
    first = 0;
  }
  if (tok.size() - first < 2 || tok.size() - first > 3)
    src.fail_line(lines.number(),
                  "the header wants 'vertices faces [edges]', not " + std::to_string(tok.size() - first) + " numbers");
  std::uint64_t count[2] = {0, 0};
  const char* what[3] = {"vertex", "face", "edge"};
  for (std::size_t k = first; k < tok.size(); ++k) {
    const auto n = to_integer(tok[k]);
    if (!n)
      src.fail_line(lines.number(),
                    std::string("the ") + what[k - first] + " count " + shown_token(tok[k]) + " is not a whole number");
    if (*n < 0)
      src.fail_line(lines.number(),
                    std::string("the ") + what[k - first] + " count " + std::to_string(*n) + " is negative");
    if (k - first < 2) count[k - first] = static_cast<std::uint64_t>(*n);
  }
  const std::uint64_t V = count[0], F = count[1];
  const std::size_t per_vertex = 3 + (normals ? 3 : 0) + (texcoords ? 2 : 0);
  // The fewest bytes a vertex line ("0 0 0\n") and a face line ("3 0 1 2\n") can take.
  check_room(src, 2.0 * per_vertex * double(V) + 8.0 * double(F) - 1.0, text.size() - lines.offset(), V, F);
  check_index_range(src, V);

  Builder b;
  b.mesh.positions.reserve(V);
  if (texcoords) b.vertex_uvs.reserve(V);
  for (std::uint64_t i = 0; i < V; ++i) {
    if (!next())
      src.fail("the header declares " + plural(V, "vertex") + ", but the file ends after " + std::to_string(i));
    const std::string name = "vertex " + std::to_string(i);
    if (tok.size() < per_vertex || tok.size() > per_vertex + 4)
      src.fail_line(lines.number(), name + " has " + plural(tok.size(), "number") + "; it needs " +
                                        std::to_string(per_vertex) + (per_vertex == 3 ? " (x y z)" : "") +
                                        ", and at most 4 more for a colour");
    Eigen::Vector3d p;
    for (int k = 0; k < 3; ++k)
      if (const auto why = read_coordinate(tok[k], p[k]); !why.empty())
        src.fail_line(lines.number(), name + ": " + why);
    for (std::size_t k = 3; k < tok.size(); ++k)
      if (!to_double(tok[k])) src.fail_line(lines.number(), name + ": " + shown_token(tok[k]) + " is not a number");
    b.mesh.positions.push_back(p);
    if (texcoords) b.vertex_uvs.emplace_back(*to_double(tok[tok.size() - 2]), *to_double(tok[tok.size() - 1]));
  }
  std::vector<int> idx;
  for (std::uint64_t f = 0; f < F; ++f) {
    if (!next())
      src.fail("the header declares " + plural(F, "face") + ", but the file ends after " + std::to_string(f));
    const std::string name = "face " + std::to_string(f);
    const auto n = to_integer(tok[0]);
    if (!n)
      src.fail_line(lines.number(), name + ": the corner count " + shown_token(tok[0]) + " is not a whole number");
    if (*n < 3)
      src.fail_line(lines.number(), name + " has " + std::to_string(*n) + " corners; a face needs at least 3");
    if (static_cast<std::uint64_t>(*n) > tok.size() - 1)
      src.fail_line(lines.number(), name + " declares " + std::to_string(*n) + " corners, but its line lists only " +
                                        std::to_string(tok.size() - 1));
    if (tok.size() - 1 - static_cast<std::size_t>(*n) > 4)
      src.fail_line(lines.number(), name + " has " + std::to_string(tok.size() - 1 - *n) +
                                        " numbers after its corners; at most 4 (a colour) may follow them");
    idx.clear();
    for (std::int64_t k = 1; k <= *n; ++k) {
      const auto v = to_integer(tok[k]);
      if (!v) src.fail_line(lines.number(), name + ": " + shown_token(tok[k]) + " is not a vertex index");
      if (*v < 0 || static_cast<std::uint64_t>(*v) >= V)
        src.fail_line(lines.number(), name + ": vertex index " + std::to_string(*v) +
                                          " is out of range (the file has " + plural(V, "vertex") +
                                          ", numbered from 0)");
      idx.push_back(static_cast<int>(*v));
    }
    for (std::size_t k = static_cast<std::size_t>(*n) + 1; k < tok.size(); ++k)
      if (!to_double(tok[k])) src.fail_line(lines.number(), name + ": " + shown_token(tok[k]) + " is not a number");
    if (texcoords)
      b.add_face_with_vertex_uvs(idx);
    else
      b.add_face(idx, nullptr);
  }
  if (next()) src.fail_line(lines.number(), "content after the " + plural(F, "face") + " the header declares");
  if (texcoords) b.use_vertex_uvs();
  return finish(std::move(b), src);
}

// ---------------------------------------------------------------------------------------------
// PLY (ascii, binary_little_endian, binary_big_endian): elements "vertex" (x, y, z; optional
// u v / s t / texture_u texture_v) and "face" (list vertex_indices or vertex_index; optional
// list texcoord, 2 per corner); other elements and properties are read and ignored.

enum class PlyType : std::uint8_t { int8, uint8, int16, uint16, int32, uint32, float32, float64 };

std::optional<PlyType> ply_type(std::string_view s) {
  static const std::pair<const char*, PlyType> names[] = {
      {"char", PlyType::int8},      {"int8", PlyType::int8},       {"uchar", PlyType::uint8},
      {"uint8", PlyType::uint8},    {"short", PlyType::int16},     {"int16", PlyType::int16},
      {"ushort", PlyType::uint16},  {"uint16", PlyType::uint16},   {"int", PlyType::int32},
      {"int32", PlyType::int32},    {"uint", PlyType::uint32},     {"uint32", PlyType::uint32},
      {"float", PlyType::float32},  {"float32", PlyType::float32}, {"double", PlyType::float64},
      {"float64", PlyType::float64}};
  for (const auto& [name, type] : names)
    if (s == name) return type;
  return std::nullopt;
}

std::size_t ply_size(PlyType t) {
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

bool ply_integer(PlyType t) {
  return t != PlyType::float32 && t != PlyType::float64;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::float32;  // of the items, for a list
  bool list = false;
  PlyType count_type = PlyType::uint8;
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> properties;
  std::size_t line = 0;
};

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

Mesh read_ply(std::string_view text, const Source& src) {
  Lines lines(text);
  std::string_view line;
  std::vector<std::string_view> tok;
  if (!lines.next(line) || line != "ply") src.fail_line(1, "not a PLY file (the first line must be 'ply')");
  enum class Format { none, ascii, little, big } format = Format::none;
  std::vector<PlyElement> elements;
  for (;;) {
    if (!lines.next(line)) src.fail("the header has no end_header line (it runs to the end of the file)");
    split(line, tok);
    const std::size_t at = lines.number();
    if (tok.empty()) continue;
    if (tok[0] == "comment" || tok[0] == "obj_info") continue;
    if (tok[0] == "end_header") {
      if (tok.size() != 1) src.fail_line(at, "end_header takes nothing after it");
      break;
    }
    if (tok[0] == "format") {
      if (format != Format::none) src.fail_line(at, "a second format line");
      if (tok.size() != 3 || tok[2] != "1.0")
        src.fail_line(at, "the format line must read 'format ascii|binary_little_endian|binary_big_endian 1.0'");
      if (tok[1] == "ascii")
        format = Format::ascii;
      else if (tok[1] == "binary_little_endian")
        format = Format::little;
      else if (tok[1] == "binary_big_endian")
        format = Format::big;
      else
        src.fail_line(at, "unknown PLY format " + shown_token(tok[1]));
    } else if (tok[0] == "element") {
      if (tok.size() != 3) src.fail_line(at, "an element line must read 'element NAME COUNT'");
      const auto n = to_integer(tok[2]);
      if (!n || *n < 0)
        src.fail_line(at, "element " + shown_token(tok[1]) + ": the count " + shown_token(tok[2]) +
                              " is not a whole number >= 0");
      elements.push_back({std::string(tok[1]), static_cast<std::uint64_t>(*n), {}, at});
    } else if (tok[0] == "property") {
      if (elements.empty()) src.fail_line(at, "a property before any element");
      PlyProperty p;
      if (tok.size() == 5 && tok[1] == "list") {
        const auto ct = ply_type(tok[2]), it = ply_type(tok[3]);
        if (!ct || !ply_integer(*ct))
          src.fail_line(at, "the list's count type " + shown_token(tok[2]) + " is not an integer type");
        if (!it) src.fail_line(at, "unknown property type " + shown_token(tok[3]));
        p = {std::string(tok[4]), *it, true, *ct};
      } else if (tok.size() == 3 && tok[1] != "list") {
        const auto t = ply_type(tok[1]);
        if (!t) src.fail_line(at, "unknown property type " + shown_token(tok[1]));
        p = {std::string(tok[2]), *t, false, PlyType::uint8};
      } else {
        src.fail_line(at, "a property line must read 'property TYPE NAME' or 'property list COUNT_TYPE TYPE NAME'");
      }
      elements.back().properties.push_back(std::move(p));
    } else {
      src.fail_line(
          at, shown_token(tok[0]) + " is not a PLY header keyword (format, element, property, comment, end_header)");
    }
  }
  const std::size_t header_lines = lines.number();
  const std::size_t body = lines.offset();
  if (format == Format::none) src.fail("the header has no format line");

  // What gonio reads, and where.
  const PlyElement* vertex = nullptr;
  const PlyElement* face = nullptr;
  for (const auto& e : elements) {
    if (e.name == "vertex" && !vertex) vertex = &e;
    if (e.name == "face" && !face) face = &e;
  }
  if (!vertex) src.fail("the header declares no vertex element");
  if (!face) src.fail("the header declares no face element (a point cloud cannot be planned)");
  auto find = [](const PlyElement& e, std::initializer_list<const char*> names) {
    for (const char* n : names)
      for (std::size_t k = 0; k < e.properties.size(); ++k)
        if (e.properties[k].name == n) return static_cast<int>(k);
    return -1;
  };
  const int px = find(*vertex, {"x"}), py = find(*vertex, {"y"}), pz = find(*vertex, {"z"});
  if (px < 0 || py < 0 || pz < 0) src.fail_line(vertex->line, "the vertex element has no x, y and z properties");
  for (int k : {px, py, pz})
    if (vertex->properties[k].list)
      src.fail_line(vertex->line, "the vertex property " + vertex->properties[k].name + " is a list");
  int pu = find(*vertex, {"u", "s", "texture_u", "texture_s"}),
      pv = find(*vertex, {"v", "t", "texture_v", "texture_t"});
  if (pu < 0 || pv < 0 || vertex->properties[pu].list || vertex->properties[pv].list) pu = pv = -1;
  const int pi = find(*face, {"vertex_indices", "vertex_index"});
  if (pi < 0 || !face->properties[pi].list || !ply_integer(face->properties[pi].type))
    src.fail_line(face->line, "the face element has no integer list vertex_indices");
  int pt = find(*face, {"texcoord"});
  if (pt >= 0 && !face->properties[pt].list) pt = -1;

  // The fewest bytes the declared elements take: binary, their sizes (a face's index list has at
  // least 3 items); ascii, a character and a separator per number.
  const bool ascii = format == Format::ascii;
  double need = 0.0;
  for (const auto& e : elements) {
    double per = 0.0;
    for (std::size_t k = 0; k < e.properties.size(); ++k) {
      const auto& p = e.properties[k];
      const double items = (&e == face && static_cast<int>(k) == pi) ? 3.0 : 0.0;
      per += ascii ? 2.0 * (1.0 + (p.list ? items : 0.0))
                   : double(p.list ? ply_size(p.count_type) + items * ply_size(p.type) : ply_size(p.type));
    }
    if (per == 0.0 && e.count > 0) src.fail_line(e.line, "element " + shown_token(e.name) + " has no properties");
    need += per * double(e.count);
  }
  check_room(src, need - (ascii ? 1.0 : 0.0), text.size() - body, vertex->count, face->count);
  check_index_range(src, vertex->count);
  const std::uint64_t V = vertex->count;

  Builder b;
  b.mesh.positions.resize(V);
  if (pu >= 0) b.vertex_uvs.resize(V);
  std::vector<double> values;             // one element's values, lists flattened
  std::vector<std::string_view> written;  // ascii: the tokens they were read from
  std::vector<std::size_t> where;         // where each property's values start in `values`
  std::vector<int> idx;
  std::vector<Eigen::Vector2d> uv;
  Lines body_lines(text, body, header_lines);
  BinaryCursor cursor(text, body, format == Format::big);

  for (const auto& e : elements) {
    const bool is_vertex = &e == vertex, is_face = &e == face;
    const std::string kind = is_vertex ? "vertex" : is_face ? "face" : "element '" + e.name + "'";
    for (std::uint64_t i = 0; i < e.count; ++i) {
      const std::string name = kind + " " + std::to_string(i);
      values.clear();
      written.clear();
      where.clear();
      const std::size_t start = ascii ? 0 : cursor.offset();
      // Refuses at this element's line or byte.
      auto fail = [&](const std::string& what) {
        if (ascii) src.fail_line(body_lines.number(), name + ": " + what);
        src.fail_byte(start, name + ": " + what);
      };
      if (ascii) {
        do {
          if (!body_lines.next(line))
            src.fail("the header declares " + plural(e.count, kind.starts_with("element") ? e.name : kind) +
                     ", but the file ends after " + std::to_string(i));
          split(line, tok);
        } while (tok.empty());
        std::size_t k = 0;
        for (const auto& p : e.properties) {
          where.push_back(values.size());
          std::uint64_t items = 1;
          if (p.list) {
            if (k >= tok.size()) fail("the line ends before the list " + p.name);
            const auto n = to_integer(tok[k]);
            if (!n || *n < 0)
              fail("the list " + p.name + "'s length " + shown_token(tok[k]) + " is not a whole number >= 0");
            ++k;
            if (static_cast<std::uint64_t>(*n) > tok.size() - k)
              fail("the list " + p.name + " declares " + std::to_string(*n) + " items, but the line holds only " +
                   std::to_string(tok.size() - k) + " more numbers");
            items = static_cast<std::uint64_t>(*n);
          }
          for (std::uint64_t j = 0; j < items; ++j, ++k) {
            if (k >= tok.size()) fail("the line ends before property " + p.name);
            std::optional<double> v;
            if (!ply_integer(p.type)) {
              v = to_double(tok[k]);
            } else if (const auto n = to_integer(tok[k])) {
              v = static_cast<double>(*n);
            }
            if (!v)
              fail("property " + p.name + ": " + shown_token(tok[k]) + " is not " +
                   (ply_integer(p.type) ? "a whole number" : "a number"));
            values.push_back(*v);
            written.push_back(tok[k]);
          }
        }
        if (k != tok.size())
          fail("the line holds " + plural(tok.size(), "number") + ", more than the header's properties take (" +
               std::to_string(k) + ")");
      } else {
        for (const auto& p : e.properties) {
          where.push_back(values.size());
          double items = 1.0;
          if (p.list) {
            if (!cursor.read(p.count_type, items)) fail("the file ends within it");
            if (items < 0) fail("the list " + p.name + " has a negative length " + shown(items));
            if (items * double(ply_size(p.type)) > double(cursor.left()))
              fail("the list " + p.name + " declares " + shown(items) + " items, more than the " +
                   std::to_string(cursor.left()) + " bytes left");
          }
          for (std::uint64_t j = 0; j < static_cast<std::uint64_t>(items); ++j) {
            double v = 0.0;
            if (!cursor.read(p.type, v)) fail("the file ends within it");
            values.push_back(v);
          }
        }
      }
      where.push_back(values.size());
      if (is_vertex) {
        Eigen::Vector3d& pos = b.mesh.positions[i];
        int axis = 0;
        for (int k : {px, py, pz}) {
          pos[axis] = values[where[k]];
          const std::string as_written = ascii ? shown_token(written[where[k]]) : shown(pos[axis]);
          if (const auto why = coordinate_problem(pos[axis], as_written); !why.empty()) fail(why);
          ++axis;
        }
        if (pu >= 0) b.vertex_uvs[i] = {values[where[pu]], values[where[pv]]};
      } else if (is_face) {
        const std::size_t n = where[pi + 1] - where[pi];
        if (n < 3) fail(plural(n, "corner") + "; a face needs at least 3");
        idx.clear();
        for (std::size_t j = where[pi]; j < where[pi + 1]; ++j) {
          const double v = values[j];
          if (!(v >= 0 && v < double(V)))
            fail("vertex index " + shown(v) + " is out of range (the file has " + plural(V, "vertex") +
                 ", numbered from 0)");
          idx.push_back(static_cast<int>(v));
        }
        if (pt >= 0) {
          if (where[pt + 1] - where[pt] != 2 * n)
            fail("its texcoord list holds " + std::to_string(where[pt + 1] - where[pt]) +
                 " numbers, not 2 per corner (" + std::to_string(2 * n) + ")");
          uv.clear();
          for (std::size_t j = where[pt]; j < where[pt + 1]; j += 2) uv.emplace_back(values[j], values[j + 1]);
          b.add_face(idx, uv.data());
        } else if (pu >= 0) {
          b.add_face_with_vertex_uvs(idx);
        } else {
          b.add_face(idx, nullptr);
        }
      }
    }
  }
  if (ascii) {
    while (body_lines.next(line)) {
      split(line, tok);
      if (!tok.empty()) src.fail_line(body_lines.number(), "content after the last element the header declares");
    }
  } else {
    const std::string_view rest = text.substr(cursor.offset());
    if (!std::all_of(rest.begin(), rest.end(), [](char c) { return is_blank(c) || c == '\n'; }))
      src.fail_byte(cursor.offset(), plural(rest.size(), "byte") + " after the last element the header declares");
  }
  if (pt < 0 && pu >= 0) b.use_vertex_uvs();
  return finish(std::move(b), src);
}

// ---------------------------------------------------------------------------------------------
// OBJ: "v x y z [w]" (or with a colour), "vt u [v [w]]", "vn", "f v[/vt][/vn] ..." with indices
// from 1 (negative: counted back from the latest); other statements are ignored.

Mesh read_obj(std::string_view text, const Source& src) {
  Lines lines(text);
  std::string_view line;
  std::vector<std::string_view> tok;
  Builder b;
  std::vector<Eigen::Vector2d> texcoords, uv;
  std::size_t normals = 0, faces = 0;
  std::vector<int> idx;
  // Resolves an index of `what` (`defined` of them so far); refuses 0 and out of range.
  auto resolve = [&](std::string_view s, std::size_t defined, const char* what, const std::string& name) {
    const auto i = to_integer(s);
    if (!i) src.fail_line(lines.number(), name + ": " + shown_token(s) + " is not a " + what + " index");
    const std::int64_t r = *i > 0 ? *i - 1 : static_cast<std::int64_t>(defined) + *i;
    if (*i == 0 || r < 0 || r >= static_cast<std::int64_t>(defined))
      src.fail_line(lines.number(), name + ": " + what + " index " + std::to_string(*i) + " is out of range (" +
                                        std::to_string(defined) + " defined above it, numbered from 1)");
    return static_cast<int>(r);
  };
  while (lines.next(line)) {
    split(line, tok);
    if (tok.empty() || tok[0].starts_with("#")) continue;
    const std::string_view kw = tok[0];
    if (kw == "v") {
      const std::string name = "vertex " + std::to_string(b.mesh.positions.size() + 1);
      if (tok.size() < 4 || tok.size() > 8)
        src.fail_line(lines.number(), name + " has " + plural(tok.size() - 1, "number") +
                                          "; it needs x y z (and at most a w or a colour)");
      Eigen::Vector3d p;
      for (int k = 0; k < 3; ++k)
        if (const auto why = read_coordinate(tok[k + 1], p[k]); !why.empty())
          src.fail_line(lines.number(), name + ": " + why);
      for (std::size_t k = 4; k < tok.size(); ++k)
        if (!to_double(tok[k])) src.fail_line(lines.number(), name + ": " + shown_token(tok[k]) + " is not a number");
      if (b.mesh.positions.size() == static_cast<std::size_t>(std::numeric_limits<int>::max()))
        src.fail_line(lines.number(), "more vertices than gonio can index");
      b.mesh.positions.push_back(p);
    } else if (kw == "vt") {
      if (tok.size() < 2 || tok.size() > 4)
        src.fail_line(lines.number(), "texture coordinate " + std::to_string(texcoords.size() + 1) + " has " +
                                          plural(tok.size() - 1, "number") + "; it needs u [v [w]]");
      Eigen::Vector2d t(0, 0);
      for (std::size_t k = 1; k < tok.size(); ++k) {
        const auto v = to_double(tok[k]);
        if (!v)
          src.fail_line(lines.number(), "texture coordinate " + std::to_string(texcoords.size() + 1) + ": " +
                                            shown_token(tok[k]) + " is not a number");
        if (k <= 2) t[k - 1] = *v;
      }
      texcoords.push_back(t);
    } else if (kw == "vn") {
      ++normals;
    } else if (kw == "f" || kw == "fo") {
      const std::string name = "face " + std::to_string(++faces);
      if (tok.size() < 4)
        src.fail_line(lines.number(), name + " has " + plural(tok.size() - 1, "corner") + "; a face needs at least 3");
      idx.clear();
      uv.clear();
      bool has_uv = true;
      for (std::size_t k = 1; k < tok.size(); ++k) {
        // v, v/vt, v//vn or v/vt/vn
        const std::string_view c = tok[k];
        const std::size_t s1 = c.find('/');
        const std::size_t s2 = s1 == std::string_view::npos ? s1 : c.find('/', s1 + 1);
        if (s2 != std::string_view::npos && c.find('/', s2 + 1) != std::string_view::npos)
          src.fail_line(lines.number(), name + ": corner " + shown_token(c) + " is not v, v/vt, v//vn or v/vt/vn");
        idx.push_back(resolve(c.substr(0, s1), b.mesh.positions.size(), "vertex", name));
        const std::string_view t = s1 == std::string_view::npos ? std::string_view() : c.substr(s1 + 1, s2 - s1 - 1);
        if (t.empty()) {
          has_uv = false;
        } else {
          uv.push_back(texcoords[resolve(t, texcoords.size(), "texture coordinate", name)]);
        }
        if (s2 != std::string_view::npos) resolve(c.substr(s2 + 1), normals, "normal", name);
      }
      b.add_face(idx, has_uv ? uv.data() : nullptr);
    }
    // Groups, objects, materials, smoothing, lines, points and free-form statements: ignored.
  }
  if (faces == 0) src.fail("the file has no faces (no 'f' lines)");
  return finish(std::move(b), src);
}

// ---------------------------------------------------------------------------------------------
// STL, binary (80 bytes, a triangle count, 50 bytes a triangle) or ascii (solid / facet normal /
// outer loop / 3 vertex / endloop / endfacet / endsolid). Corners at one position are merged.

// Corners of an STL triangle soup at one position become one vertex (so normals can be shared).
void merge_corners(Mesh& m) {
  const std::vector<int> first = first_equal(
      m.positions.size(), [&](std::size_t v) { return position_hash(m.positions[v]); },
      [&](std::size_t a, std::size_t b) { return m.positions[a] == m.positions[b]; });
  std::vector<int> id(m.positions.size(), -1);
  std::vector<Eigen::Vector3d> positions;
  for (std::size_t v = 0; v < m.positions.size(); ++v) {
    if (first[v] == static_cast<int>(v)) {
      id[v] = static_cast<int>(positions.size());
      positions.push_back(m.positions[v]);
    }
  }
  for (auto& t : m.triangles)
    for (int& v : t) v = id[first[v]];
  m.positions = std::move(positions);
}

Mesh read_stl(std::string_view text, const Source& src) {
  Builder b;
  std::vector<int> idx(3);
  const bool solid = [&] {
    std::size_t i = 0;
    while (i < text.size() && (is_blank(text[i]) || text[i] == '\n')) ++i;
    return text.substr(i).starts_with("solid");
  }();
  std::uint32_t count = 0;
  if (text.size() >= 84) {
    double n = 0.0;
    BinaryCursor(text, 80, false).read(PlyType::uint32, n);
    count = static_cast<std::uint32_t>(n);
  }
  const bool sized_as_binary = text.size() >= 84 && text.size() == 84 + 50ull * count;
  // Binary files may begin with "solid" too; an ascii one has "facet" or "endsolid" next.
  bool ascii = solid;
  if (solid && sized_as_binary) {
    Lines l(text);
    std::string_view line;
    std::vector<std::string_view> tok;
    l.next(line);
    while (l.next(line)) {
      split(line, tok);
      if (!tok.empty()) break;
    }
    ascii = !tok.empty() && (tok[0] == "facet" || tok[0] == "endsolid");
  }
  if (!ascii) {
    if (text.size() < 84) src.fail("not an STL file: too short for binary STL, and it does not begin with 'solid'");
    if (!sized_as_binary)
      src.fail("the binary STL header declares " + plural(count, "triangle") + ", which take " +
               std::to_string(84 + 50ull * count) + " bytes, but the file has " + std::to_string(text.size()));
    if (3ull * count > static_cast<std::uint64_t>(std::numeric_limits<int>::max()))
      src.fail("the binary STL header declares " + plural(count, "triangle") + ", more than gonio can index");
    BinaryCursor cursor(text, 84, false);
    b.mesh.positions.reserve(3ull * count);  // the size matched: 50 bytes a triangle
    b.mesh.triangles.reserve(count);
    for (std::uint32_t t = 0; t < count; ++t) {
      const std::size_t start = cursor.offset();
      cursor.skip(12);  // the facet normal: recomputed
      for (int c = 0; c < 3; ++c) {
        Eigen::Vector3d p;
        for (int k = 0; k < 3; ++k) {
          cursor.read(PlyType::float32, p[k]);
          if (const auto why = coordinate_problem(p[k], shown(p[k])); !why.empty())
            src.fail_byte(start, "triangle " + std::to_string(t) + ": " + why);
        }
        idx[c] = static_cast<int>(b.mesh.positions.size());
        b.mesh.positions.push_back(p);
      }
      cursor.skip(2);  // attribute bytes
      b.add_face(idx, nullptr);
    }
    merge_corners(b.mesh);
    return finish(std::move(b), src);
  }

  Lines lines(text);
  std::string_view line;
  std::vector<std::string_view> tok;
  enum class State { outside, solid, facet, loop, end_loop } state = State::outside;
  std::size_t facets = 0, corners = 0, facet_line = 0;
  auto expect = [&](const char* what) {
    src.fail_line(lines.number(), shown_token(tok[0]) + " where " + what + " should be");
  };
  while (lines.next(line)) {
    split(line, tok);
    if (tok.empty()) continue;
    const std::string_view kw = tok[0];
    switch (state) {
      case State::outside:
        if (kw != "solid") expect("'solid'");
        state = State::solid;
        break;
      case State::solid:
        if (kw == "endsolid") {
          state = State::outside;
        } else if (kw == "facet") {
          state = State::facet;
          facet_line = lines.number();
          corners = 0;
          ++facets;
        } else {
          expect("'facet' or 'endsolid'");
        }
        break;
      case State::facet:
        if (kw != "outer" || tok.size() != 2 || tok[1] != "loop") expect("'outer loop'");
        state = State::loop;
        break;
      case State::loop:
        if (kw == "vertex") {
          const std::string name = "facet " + std::to_string(facets) + ", vertex " + std::to_string(corners + 1);
          if (tok.size() != 4)
            src.fail_line(lines.number(), name + " has " + plural(tok.size() - 1, "number") + ", not x y z");
          if (corners == 3)
            src.fail_line(lines.number(), "facet " + std::to_string(facets) + " has more than 3 vertices");
          Eigen::Vector3d p;
          for (int k = 0; k < 3; ++k)
            if (const auto why = read_coordinate(tok[k + 1], p[k]); !why.empty())
              src.fail_line(lines.number(), name + ": " + why);
          if (b.mesh.positions.size() >= static_cast<std::size_t>(std::numeric_limits<int>::max()))
            src.fail_line(lines.number(), "more vertices than gonio can index");
          idx[corners++] = static_cast<int>(b.mesh.positions.size());
          b.mesh.positions.push_back(p);
        } else if (kw == "endloop") {
          if (corners != 3)
            src.fail_line(lines.number(),
                          "facet " + std::to_string(facets) + " has " + plural(corners, "vertex") + ", not 3");
          b.add_face(idx, nullptr);
          state = State::end_loop;
        } else {
          expect("'vertex' or 'endloop'");
        }
        break;
      case State::end_loop:
        if (kw != "endfacet") expect("'endfacet'");
        state = State::solid;
        break;
    }
  }
  if (state != State::outside && state != State::solid)
    src.fail("the file ends inside facet " + std::to_string(facets) + " (begun at line " + std::to_string(facet_line) +
             ")");
  if (state == State::solid) src.fail("the file ends before 'endsolid'");
  merge_corners(b.mesh);
  return finish(std::move(b), src);
}

// Corner normals around one vertex: each corner averages the (area-weighted) normals of the
// faces around the vertex within the crease angle of its own face. `corners` are 3t+c.
class VertexSmoother {
 public:
  VertexSmoother(const std::vector<Eigen::Vector3d>& face_normal, const std::vector<Eigen::Vector3d>& weighted,
                 double cos_crease)
      : face_normal_(face_normal), weighted_(weighted), cos_(cos_crease) {}

  void run(const std::uint32_t* corners, std::size_t k, std::vector<Eigen::Vector3d>& out) {
    if (k <= 32) {  // every pair
      for (std::size_t a = 0; a < k; ++a) {
        const std::size_t t = corners[a] / 3;
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        for (std::size_t b = 0; b < k; ++b) {
          const std::size_t f = corners[b] / 3;
          if (face_normal_[f].dot(face_normal_[t]) >= cos_) sum += weighted_[f];
        }
        out[corners[a]] = sum.norm() > 0 ? sum.normalized() : face_normal_[t];
      }
      return;
    }
    // Many faces (a fan's centre, a cone's apex), where every pair would cost k^2: faces with
    // one normal form one group, and the groups go into a k-d tree over normal space whose
    // nodes inside or outside a corner's crease cone are taken or left whole.
    order_.assign(corners, corners + k);
    auto normal_of = [&](std::uint32_t c) -> const Eigen::Vector3d& { return face_normal_[c / 3]; };
    std::sort(order_.begin(), order_.end(), [&](std::uint32_t a, std::uint32_t b) {
      const Eigen::Vector3d &p = normal_of(a), &q = normal_of(b);
      return std::lexicographical_compare(p.data(), p.data() + 3, q.data(), q.data() + 3);
    });
    groups_.clear();
    for (std::uint32_t c : order_) {
      if (groups_.empty() || groups_.back().normal != normal_of(c))
        groups_.push_back({normal_of(c), Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()});
      groups_.back().weight += weighted_[c / 3];
    }
    tree_.assign(groups_.size(), 0);
    std::size_t finite = 0;
    for (std::size_t g = 0; g < groups_.size(); ++g)
      if (groups_[g].normal.allFinite()) tree_[finite++] = static_cast<std::uint32_t>(g);  // others never match
    tree_.resize(finite);
    nodes_.clear();
    if (finite > 0) build(0, static_cast<std::uint32_t>(finite));
    for (auto& g : groups_) g.sum = g.normal.allFinite() ? sum_within_crease(g.normal) : Eigen::Vector3d::Zero();
    std::size_t gi = 0;
    for (std::size_t i = 0; i < order_.size(); ++i) {
      if (i > 0 && normal_of(order_[i]) != normal_of(order_[i - 1])) ++gi;
      const Eigen::Vector3d& sum = groups_[gi].sum;
      out[order_[i]] = sum.norm() > 0 ? sum.normalized() : normal_of(order_[i]);
    }
  }

 private:
  struct Group {
    Eigen::Vector3d normal, weight, sum;
  };
  struct Node {
    Eigen::Vector3d lo, hi, weight;  // bounds of the normals below, their summed weight
    std::uint32_t begin, end;        // in tree_
    std::int32_t left, right;        // children, -1 for a leaf
  };

  std::int32_t build(std::uint32_t begin, std::uint32_t end) {
    const auto id = static_cast<std::int32_t>(nodes_.size());
    Node n{groups_[tree_[begin]].normal, groups_[tree_[begin]].normal, Eigen::Vector3d::Zero(), begin, end, -1, -1};
    for (std::uint32_t i = begin; i < end; ++i) {
      const Group& g = groups_[tree_[i]];
      n.lo = n.lo.cwiseMin(g.normal);
      n.hi = n.hi.cwiseMax(g.normal);
      n.weight += g.weight;
    }
    nodes_.push_back(n);
    if (end - begin > 8) {
      int axis = 0;
      (n.hi - n.lo).maxCoeff(&axis);
      const std::uint32_t mid = begin + (end - begin) / 2;
      std::nth_element(
          tree_.begin() + begin, tree_.begin() + mid, tree_.begin() + end,
          [&](std::uint32_t a, std::uint32_t b) { return groups_[a].normal[axis] < groups_[b].normal[axis]; });
      const std::int32_t left = build(begin, mid);
      const std::int32_t right = build(mid, end);
      nodes_[id].left = left;
      nodes_[id].right = right;
    }
    return id;
  }

  Eigen::Vector3d sum_within_crease(const Eigen::Vector3d& q) {
    constexpr double margin = 1e-12;  // nodes this near the crease are tested group by group
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    stack_.assign(1, 0);
    while (!stack_.empty()) {
      const Node& n = nodes_[stack_.back()];
      stack_.pop_back();
      double lo = 0.0, hi = 0.0;  // of q . x over the node's box
      for (int i = 0; i < 3; ++i) {
        const double a = q[i] * n.lo[i], b = q[i] * n.hi[i];
        lo += std::min(a, b);
        hi += std::max(a, b);
      }
      if (lo >= cos_ + margin) {
        sum += n.weight;
      } else if (!(hi >= cos_ - margin)) {
        continue;
      } else if (n.left < 0) {
        for (std::uint32_t i = n.begin; i < n.end; ++i)
          if (groups_[tree_[i]].normal.dot(q) >= cos_) sum += groups_[tree_[i]].weight;
      } else {
        stack_.push_back(n.left);
        stack_.push_back(n.right);
      }
    }
    return sum;
  }

  const std::vector<Eigen::Vector3d>& face_normal_;
  const std::vector<Eigen::Vector3d>& weighted_;
  double cos_;
  std::vector<std::uint32_t> order_, tree_;
  std::vector<Group> groups_;
  std::vector<Node> nodes_;
  std::vector<std::int32_t> stack_;
};

}  // namespace

double Mesh::area() const {
  double a = 0.0;
  for (const auto& t : triangles)
    a += 0.5 * (positions[t[1]] - positions[t[0]]).cross(positions[t[2]] - positions[t[0]]).norm();
  return a;
}

std::string Mesh::load_note() const {
  std::string note;
  if (degenerate_triangles > 0) note = plural(degenerate_triangles, "zero-area triangle");
  if (duplicate_triangles > 0)
    note += (note.empty() ? "" : " and ") + plural(duplicate_triangles, "duplicate triangle");
  return note.empty() ? note : "dropped " + note;
}

Mesh load_mesh(const std::filesystem::path& path) {
  const Source src(path);
  const std::string ext = lower(path.extension().string());
  if (ext != ".obj" && ext != ".ply" && ext != ".off" && ext != ".stl")
    src.fail("unsupported format '" + ext + "' (use OBJ, PLY, OFF or STL)");
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) src.fail("no such file");
  std::ifstream in(path, std::ios::binary);
  if (!in.good()) src.fail("cannot be opened for reading");
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) src.fail("cannot be opened for reading");
  if (size == 0) src.fail("the file is empty");
  std::string text(size, '\0');
  in.read(text.data(), static_cast<std::streamsize>(size));
  text.resize(static_cast<std::size_t>(in.gcount()));
  if (text.empty()) src.fail("cannot be read");
  if (ext == ".off") return read_off(text, src);
  if (ext == ".ply") return read_ply(text, src);
  if (ext == ".stl") return read_stl(text, src);
  return read_obj(text, src);
}

void compute_corner_normals(Mesh& m, double crease_angle) {
  const std::size_t T = m.triangles.size(), V = m.positions.size();
  std::vector<Eigen::Vector3d> face_normal(T), weighted(T);
  for (std::size_t t = 0; t < T; ++t) {
    const auto& tri = m.triangles[t];
    const Eigen::Vector3d n =
        (m.positions[tri[1]] - m.positions[tri[0]]).cross(m.positions[tri[2]] - m.positions[tri[0]]);
    weighted[t] = n;  // |n| = twice the area: area weighting
    face_normal[t] = n.normalized();
  }
  // The corners (3t + c) around each vertex, vertex by vertex.
  std::vector<std::size_t> start(V + 1, 0);
  for (const auto& tri : m.triangles)
    for (int v : tri) ++start[v + 1];
  for (std::size_t v = 0; v < V; ++v) start[v + 1] += start[v];
  std::vector<std::uint32_t> corners(3 * T);
  {
    std::vector<std::size_t> fill(start.begin(), start.end() - 1);
    for (std::size_t t = 0; t < T; ++t)
      for (int c = 0; c < 3; ++c) corners[fill[m.triangles[t][c]]++] = static_cast<std::uint32_t>(3 * t + c);
  }
  m.corner_normals.assign(3 * T, Eigen::Vector3d::Zero());
  VertexSmoother smoother(face_normal, weighted, std::cos(crease_angle));
  for (std::size_t v = 0; v < V; ++v)
    smoother.run(corners.data() + start[v], start[v + 1] - start[v], m.corner_normals);
}

double normalise_to_unit_sphere(Mesh& m) {
  Eigen::Vector3d lo = m.positions[0], hi = m.positions[0];
  for (const auto& p : m.positions) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const Eigen::Vector3d centre = 0.5 * (lo + hi);
  double radius = 0.0;
  for (const auto& t : m.triangles)
    for (int v : t) radius = std::max(radius, (m.positions[v] - centre).norm());
  if (!(radius > 0.0)) throw MeshError("the mesh has no extent");
  for (auto& p : m.positions) p = (p - centre) / radius;
  return radius;
}

Mesh make_sphere(int subdivisions) {
  Mesh m;
  const double g = (1.0 + std::sqrt(5.0)) / 2.0;
  m.positions = {{-1, g, 0},  {1, g, 0},  {-1, -g, 0}, {1, -g, 0}, {0, -1, g},  {0, 1, g},
                 {0, -1, -g}, {0, 1, -g}, {g, 0, -1},  {g, 0, 1},  {-g, 0, -1}, {-g, 0, 1}};
  for (auto& p : m.positions) p.normalize();
  m.triangles = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                 {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                 {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<int, int>, int> midpoint;
    auto mid = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      auto it = midpoint.find(key);
      if (it != midpoint.end()) return it->second;
      m.positions.push_back((m.positions[a] + m.positions[b]).normalized());
      return midpoint[key] = static_cast<int>(m.positions.size() - 1);
    };
    std::vector<std::array<int, 3>> next;
    for (const auto& t : m.triangles) {
      const int ab = mid(t[0], t[1]), bc = mid(t[1], t[2]), ca = mid(t[2], t[0]);
      next.push_back({t[0], ab, ca});
      next.push_back({t[1], bc, ab});
      next.push_back({t[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    m.triangles = std::move(next);
  }
  compute_corner_normals(m, kCreaseAngle);
  return m;
}

Mesh make_torus(double major, double minor, int rings, int sides) {
  Mesh m;
  for (int i = 0; i < rings; ++i) {
    const double u = 2 * std::numbers::pi * i / rings;
    for (int j = 0; j < sides; ++j) {
      const double v = 2 * std::numbers::pi * j / sides;
      const double r = major + minor * std::cos(v);
      m.positions.emplace_back(r * std::cos(u), r * std::sin(u), minor * std::sin(v));
    }
  }
  auto id = [&](int i, int j) { return (i % rings) * sides + (j % sides); };
  for (int i = 0; i < rings; ++i)
    for (int j = 0; j < sides; ++j) {
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  compute_corner_normals(m, kCreaseAngle);
  return m;
}

Mesh load_mesh_or_builtin(std::string_view name) {
  if (name == "sphere") return make_sphere();
  if (name == "torus") return make_torus();
  return load_mesh(std::filesystem::path(name));
}

void orient_mesh(Mesh& mesh, UpAxis up, double turn) {
  // y up to z up is a quarter turn about x: (x, y, z) -> (x, -z, y), which keeps the winding.
  Eigen::Matrix3d R = Eigen::AngleAxisd(turn, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  if (up == UpAxis::y) R = R * Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  for (auto& p : mesh.positions) p = R * p;
  for (auto& n : mesh.corner_normals) n = R * n;
}

}  // namespace gonio::planner
