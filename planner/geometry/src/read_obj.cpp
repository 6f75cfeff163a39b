#include "mesh_reading.h"

#include <cstring>
#include <limits>
#include <map>

// OBJ: "v x y z [w]" (or with a colour), "vt u [v [w]]", "vn", "f v[/vt][/vn] ..." with indices
// from 1 (negative: counted back from the latest); other statements are ignored.

namespace gonio::geometry::detail {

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

}  // namespace gonio::geometry::detail
