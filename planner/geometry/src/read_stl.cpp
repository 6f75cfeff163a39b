#include "mesh_reading.h"

#include <cstring>
#include <limits>
#include <map>

// STL, binary (80 bytes, a triangle count, 50 bytes a triangle) or ascii (solid / facet normal /
// outer loop / 3 vertex / endloop / endfacet / endsolid). Corners at one position are merged.

namespace gonio::geometry::detail {

namespace {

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

}  // namespace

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

}  // namespace gonio::geometry::detail
