#include "mesh_reading.h"

#include <cstring>
#include <limits>
#include <map>

// OFF: [ST][C][N]OFF, then "vertices faces [edges]", vertex lines "x y z [normal] [colour] [u v]",
// face lines "n i0 ... i(n-1) [colour]"; vertices numbered from 0; '#' starts a comment.

namespace gonio::geometry::detail {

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

}  // namespace gonio::geometry::detail
