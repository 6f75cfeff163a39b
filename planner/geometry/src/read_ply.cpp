#include "mesh_reading.h"

#include <cstring>
#include <limits>
#include <map>

// PLY (ascii, binary_little_endian, binary_big_endian): elements "vertex" (x, y, z; optional
// u v / s t / texture_u texture_v) and "face" (list vertex_indices or vertex_index; optional
// list texcoord, 2 per corner); other elements and properties are read and ignored.

namespace gonio::geometry::detail {

namespace {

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

}  // namespace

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

}  // namespace gonio::geometry::detail
