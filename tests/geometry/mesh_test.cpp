#include "gonio/geometry/mesh.h"

#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>
#include <set>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "../test_support.h"

namespace gonio::geometry {
namespace {

using test::Contains;
using test::write_temp;

std::string message_of(const std::filesystem::path& p) {
  try {
    load_mesh(p);
  } catch (const MeshError& e) {
    return e.what();
  }
  return "(no error)";
}

int euler_characteristic(const Mesh& m) {
  std::set<std::pair<int, int>> edges;
  for (const auto& t : m.triangles)
    for (int c = 0; c < 3; ++c) edges.insert(std::minmax(t[c], t[(c + 1) % 3]));
  return static_cast<int>(m.positions.size()) - static_cast<int>(edges.size()) + static_cast<int>(m.triangles.size());
}

const char* kTetraObj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";

TEST(Mesh, ReadsEveryFormatAlike) {
  const double expected = 1.5 + std::sqrt(3.0) / 2.0;  // three right triangles + the slanted face
  const std::string off = "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 4\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
  std::string stl = "solid t\n";
  const double v[4][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  for (auto f : {std::array{0, 2, 1}, std::array{0, 1, 3}, std::array{0, 3, 2}, std::array{1, 2, 3}}) {
    stl += "facet normal 0 0 0\nouter loop\n";
    for (int c : f)
      stl += "vertex " + std::to_string(v[c][0]) + " " + std::to_string(v[c][1]) + " " + std::to_string(v[c][2]) + "\n";
    stl += "endloop\nendfacet\n";
  }
  stl += "endsolid t\n";
  for (const auto& [name, text] : {std::pair{"t.obj", std::string(kTetraObj)}, std::pair{"t.off", off},
                                   std::pair{"t.ply", ply}, std::pair{"t.stl", stl}}) {
    const Mesh m = load_mesh(write_temp(name, text));
    EXPECT_EQ(m.triangles.size(), 4u) << name;
    EXPECT_NEAR(m.area(), expected, 1e-6) << name;
    EXPECT_FALSE(m.has_uvs()) << name;
    ASSERT_EQ(m.corner_normals.size(), 12u) << name;
    for (const auto& n : m.corner_normals) EXPECT_NEAR(n.norm(), 1.0, 1e-12) << name;
  }
}

TEST(Mesh, ReadsUvsOfTheDuck) {
  const Mesh m = load_mesh(test::kDuck);
  EXPECT_EQ(m.triangles.size(), 4212u);
  ASSERT_TRUE(m.has_uvs());
  EXPECT_EQ(m.corner_uvs.size(), 3 * m.triangles.size());
  for (const auto& uv : m.corner_uvs) {
    EXPECT_GE(uv.x(), 0.0);
    EXPECT_LE(uv.x(), 1.0);
  }
}

TEST(Mesh, KeepsNonManifoldEdgesAndOpenBoundaries) {
  // Three triangles on one edge (non-manifold) and nothing closing them (open).
  const Mesh fin = load_mesh(write_temp("fin.obj",
                                        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\n"
                                        "f 1 2 3\nf 2 1 4\nf 1 2 5\n"));
  EXPECT_EQ(fin.triangles.size(), 3u);
  EXPECT_NEAR(fin.area(), 1.5, 1e-12);
}

TEST(Mesh, DropsDegenerateTriangles) {
  const Mesh m = load_mesh(write_temp("d.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 2 4\n"));
  EXPECT_EQ(m.triangles.size(), 1u);
  EXPECT_EQ(m.degenerate_triangles, 1u);
  EXPECT_EQ(m.load_note(), "dropped 1 zero-area triangle");
}

TEST(Mesh, BadInputNamesTheFileAndTheProblem) {
  EXPECT_TRUE(Contains(message_of("/nonexistent/x.obj"), "'/nonexistent/x.obj': no such file"));
  EXPECT_TRUE(Contains(message_of(write_temp("e.obj", "")), "empty"));
  EXPECT_TRUE(Contains(message_of(write_temp("g.obj", "this is not a mesh\n")), "/g.obj': the file has no faces"));
  EXPECT_TRUE(Contains(message_of(write_temp("b.ply", "ply\ngarbage\n")),
                       "/b.ply': line 2: 'garbage' is not a PLY header keyword"));
  EXPECT_TRUE(Contains(message_of(write_temp("x.dae", "<xml/>")), "unsupported format '.dae'"));
  EXPECT_TRUE(Contains(message_of(write_temp("n.obj", "v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")),
                       "/n.obj': line 1: vertex 1: coordinate 'nan' is not a number"));
  // A binary STL can carry a NaN that parses.
  std::string stl(80, ' ');
  const std::uint32_t count = 1;
  stl.append(reinterpret_cast<const char*>(&count), 4);
  const float tri[12] = {0, 0, 1, 0, 0, NAN, 1, 0, 0, 0, 1, 0};
  stl.append(reinterpret_cast<const char*>(tri), sizeof tri);
  stl.append(2, '\0');
  EXPECT_TRUE(
      Contains(message_of(write_temp("n.stl", stl)), "/n.stl': byte 84: triangle 0: coordinate nan is not a number"));
  EXPECT_TRUE(Contains(message_of(write_temp("z.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")), "zero area"));
  EXPECT_THROW(load_mesh_or_builtin("cube-that-does-not-exist"), MeshError);
}

// Bad files, as reported in issue 12 ("Meshes"): each is refused with one message naming the
// file, the line (or byte) and the element, whatever the file's size claims.

template <typename T>
void put(std::string& s, T v) {
  s.append(reinterpret_cast<const char*>(&v), sizeof v);
}

const char* kPlyTriangleHeader =
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
    "element face 1\nproperty list uchar int vertex_indices\n";

TEST(MeshFiles, PlyHeaderWithoutEndHeaderIsRefused) {
  // A header that never ends must end at the end of the file, not loop.
  EXPECT_TRUE(Contains(message_of(write_temp("noend.ply", kPlyTriangleHeader)),
                       "/noend.ply': the header has no end_header line"));
  EXPECT_TRUE(Contains(message_of(write_temp("typo.ply", std::string(kPlyTriangleHeader) + "end_headr\n0 0 0\n")),
                       "/typo.ply': line 9: 'end_headr' is not a PLY header keyword"));
}

TEST(MeshFiles, BinaryPlyCutShortIsRefused) {
  const std::string header =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  EXPECT_TRUE(Contains(message_of(write_temp("cut.ply", header)),
                       "/cut.ply': the header declares 3 vertices and 1 face, but the file ends after its header"));
  // Long enough for the counts, but the face's list claims more than is left.
  std::string body;
  for (float c : {0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}) put(body, c);
  put(body, std::uint8_t{200});
  for (int i : {0, 1, 2}) put(body, i);
  EXPECT_TRUE(Contains(message_of(write_temp("list.ply", header + body)),
                       "/list.ply': byte " + std::to_string(header.size() + 36) +
                           ": face 0: the list vertex_indices declares 200 items, more than the 12 bytes left"));
  // Just right, it reads.
  body[36] = 3;
  EXPECT_EQ(load_mesh(write_temp("ok.ply", header + body)).triangles.size(), 1u);
}

TEST(MeshFiles, CountThatIsNotANumberIsRefusedAtItsLine) {
  std::string ply = kPlyTriangleHeader;
  ply.replace(ply.find("vertex 3"), 8, "vertex abc");
  EXPECT_TRUE(Contains(message_of(write_temp("abc.ply", ply + "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")),
                       "/abc.ply': line 3: element 'vertex': the count 'abc' is not a whole number"));
  EXPECT_TRUE(Contains(message_of(write_temp("abc.off", "OFF\n3 x 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")),
                       "/abc.off': line 2: the face count 'x' is not a whole number"));
}

TEST(MeshFiles, FaceLineWithHugeCornerCountIsRefused) {
  EXPECT_TRUE(Contains(message_of(write_temp("big.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2000000000 0 1 2\n")),
                       "/big.off': line 6: face 0 declares 2000000000 corners, but its line lists only 3"));
  EXPECT_TRUE(Contains(message_of(write_temp("two.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n# padding\n")),
                       "/two.off': line 6: face 0 has 2 corners; a face needs at least 3"));
}

TEST(MeshFiles, CountsTheFileCannotHoldAreRefusedBeforeAnythingIsAllocated) {
  // The message comes from comparing the declared counts with the file's size: nothing was
  // reserved for two billion vertices, nothing was read past the header.
  std::string ply = kPlyTriangleHeader;
  ply.replace(ply.find("vertex 3"), 8, "vertex 2000000000");
  EXPECT_TRUE(Contains(message_of(write_temp("huge.ply", ply + "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")),
                       "/huge.ply': the header declares 2000000000 vertices and 1 face, which take at least "
                       "12000000007 bytes, but only 26 follow the header"));
  EXPECT_TRUE(Contains(message_of(write_temp("huge.off", "OFF\n2000000000 1 0\n0 0 0\n")),
                       "/huge.off': the header declares 2000000000 vertices and 1 face, which take at least"));
  // More bytes than any integer type holds (found by fuzzing: the message overflowed).
  EXPECT_TRUE(Contains(message_of(write_temp("huger.off", "OFF\n4 6666666666666666666 0\n0 0 0\n")),
                       "/huger.off': the header declares 4 vertices and 6666666666666666666 faces, which take at "
                       "least 5333333333333333"));
  std::string stl(80, ' ');
  put(stl, std::uint32_t{2000000000});
  stl.append(50, '\0');
  EXPECT_TRUE(Contains(message_of(write_temp("huge.stl", stl)),
                       "/huge.stl': the binary STL header declares 2000000000 triangles, which take 100000000084 "
                       "bytes, but the file has 134"));
}

TEST(MeshFiles, NonFiniteAndHugeCoordinatesAreRefusedNotDropped) {
  // Four triangles on six vertices: dropping the bad vertex would renumber the rest and turn
  // four triangles into one.
  for (const auto& [bad, why] :
       {std::pair{"nan", "coordinate 'nan' is not a number"}, std::pair{"inf", "coordinate 'inf' is infinite"},
        std::pair{"1e300", "coordinate '1e300' is out of range (a coordinate may be at most 1e12 in magnitude)"},
        std::pair{"1e400", "coordinate '1e400' is out of range"}}) {
    const std::string b = bad;
    const std::string off =
        "OFF\n6 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 " + b + "\n1 1 0\n1 1 1\n3 0 1 2\n3 1 4 2\n3 3 4 5\n3 0 4 5\n";
    EXPECT_TRUE(Contains(message_of(write_temp("v.off", off)), "/v.off': line 6: vertex 3: " + std::string(why)));
    const std::string obj =
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 " + b + "\nv 1 1 0\nv 1 1 1\nf 1 2 3\nf 2 5 3\nf 4 5 6\nf 1 5 6\n";
    EXPECT_TRUE(Contains(message_of(write_temp("v.obj", obj)), "/v.obj': line 4: vertex 4: " + std::string(why)));
    std::string ply = kPlyTriangleHeader;
    ply += "end_header\n0 0 0\n1 " + b + " 0\n0 1 0\n3 0 1 2\n";
    EXPECT_TRUE(Contains(message_of(write_temp("v.ply", ply)), "/v.ply': line 11: vertex 1: " + std::string(why)));
    const std::string stl = "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 " + b +
                            "\nvertex 0 1 0\nendloop\nendfacet\nendsolid s\n";
    EXPECT_TRUE(
        Contains(message_of(write_temp("v.stl", stl)), "/v.stl': line 5: facet 1, vertex 2: " + std::string(why)));
  }
  // Binary PLY: a double that parses.
  std::string ply =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\n"
      "property double z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  const std::size_t body = ply.size();
  for (double c : {0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1e300, 0.0}) put(ply, c);
  put(ply, std::uint8_t{3});
  for (int i : {0, 1, 2}) put(ply, i);
  EXPECT_TRUE(Contains(message_of(write_temp("b.ply", ply)),
                       "/b.ply': byte " + std::to_string(body + 48) + ": vertex 2: coordinate 1e+300 is out of range"));
}

TEST(MeshFiles, FaceIndexBeyondTheVertexCountIsRefusedNotDropped) {
  EXPECT_TRUE(
      Contains(message_of(write_temp("r.off", "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 7\n")),
               "/r.off': line 7: face 1: vertex index 7 is out of range (the file has 3 vertices, numbered from 0)"));
  EXPECT_TRUE(
      Contains(message_of(write_temp("r.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n")),
               "/r.obj': line 5: face 2: vertex index 9 is out of range (3 defined above it, numbered from 1)"));
  EXPECT_TRUE(Contains(message_of(write_temp("z.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n")),
                       "/z.obj': line 4: face 1: vertex index 0 is out of range"));
  EXPECT_TRUE(Contains(message_of(write_temp("t.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/2 3/1\n")),
                       "/t.obj': line 5: face 1: texture coordinate index 2 is out of range"));
  EXPECT_TRUE(Contains(
      message_of(write_temp("r.ply", std::string(kPlyTriangleHeader) + "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n")),
      "/r.ply': line 13: face 0: vertex index 3 is out of range (the file has 3 vertices"));
  EXPECT_TRUE(Contains(
      message_of(write_temp("n.ply", std::string(kPlyTriangleHeader) + "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n")),
      "/n.ply': line 13: face 0: vertex index -1 is out of range"));
}

TEST(MeshFiles, FewerOrMoreFacesThanTheHeaderDeclaresAreRefused) {
  const std::string vertices = "0 0 0\n1 0 0\n0 1 0\n0 0 1\n", faces = "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
  // 40 promised, 4 present: refused, never 40 triangles made up.
  EXPECT_TRUE(Contains(message_of(write_temp("40.off", "OFF\n4 40 0\n" + vertices + faces)),
                       "/40.off': the header declares 4 vertices and 40 faces, which take at least 343 bytes, but "
                       "only 56 follow the header"));
  // Padded with comments so the size allows it: the faces run out.
  EXPECT_TRUE(
      Contains(message_of(write_temp("40c.off", "OFF\n4 40 0\n" + vertices + faces + std::string(400, '#') + "\n")),
               "/40c.off': the header declares 40 faces, but the file ends after 4"));
  EXPECT_TRUE(Contains(message_of(write_temp("3.off", "OFF\n4 3 0\n" + vertices + faces)),
                       "/3.off': line 10: content after the 3 faces the header declares"));
  std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 5\nproperty list uchar int vertex_indices\nend_header\n";
  EXPECT_TRUE(Contains(message_of(write_temp("5.ply", ply + vertices + faces + "\n\n\n\n\n\n\n\n")),
                       "/5.ply': the header declares 5 faces, but the file ends after 4"));
  EXPECT_TRUE(Contains(message_of(write_temp("0.ply", ply + vertices + "0\n" + faces + "\n\n\n\n\n\n")),
                       "/0.ply': line 14: face 0: 0 corners; a face needs at least 3"));
  EXPECT_TRUE(Contains(message_of(write_temp("t.stl", "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n")),
                       "/t.stl': the file ends inside facet 1 (begun at line 2)"));
}

TEST(MeshFiles, OffWithOnlyItsHeaderOrNegativeCountsIsRefusedByName) {
  // These failed with a bare std::bad_alloc.
  EXPECT_EQ(message_of(write_temp("h.off", "OFF\n4 4 0\n")),
            "mesh '" + write_temp("h.off", "OFF\n4 4 0\n").string() +
                "': the header declares 4 vertices and 4 faces, but the file ends after its header");
  const std::string rest = "0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n";
  EXPECT_TRUE(Contains(message_of(write_temp("nv.off", "OFF\n-4 1 0\n" + rest)),
                       "/nv.off': line 2: the vertex count -4 is negative"));
  EXPECT_TRUE(Contains(message_of(write_temp("nf.off", "OFF\n4 -1 0\n" + rest)),
                       "/nf.off': line 2: the face count -1 is negative"));
  std::string ply = kPlyTriangleHeader;
  ply.replace(ply.find("face 1"), 6, "face -1");
  EXPECT_TRUE(Contains(message_of(write_temp("n.ply", ply + "end_header\n")),
                       "/n.ply': line 7: element 'face': the count '-1' is not a whole number >= 0"));
}

TEST(MeshFiles, ReadersPrintNothingOfTheirOwn) {
  // One message, in the exception, and nothing printed beside it.
  testing::internal::CaptureStderr();
  testing::internal::CaptureStdout();
  for (const auto& [name, text] :
       {std::pair{"a.ply", std::string(kPlyTriangleHeader)},
        std::pair{"b.ply", std::string(kPlyTriangleHeader) + "property float q\nend_header\n"},
        std::pair{"c.off", std::string("OFF\n3 1\n0 0 0\n1 0 0\n0 1 0\n3 0 1 x\n")},
        std::pair{"d.obj", std::string("v 0 0 0\nf 1 2 3\n")}, std::pair{"e.stl", std::string("solid\nfacet\n")}})
    EXPECT_THROW(load_mesh(write_temp(name, text)), MeshError) << name;
  EXPECT_EQ(testing::internal::GetCapturedStdout(), "");
  EXPECT_EQ(testing::internal::GetCapturedStderr(), "");
}

TEST(MeshFiles, DuplicateTrianglesAreDroppedAndCounted) {
  // 2,000 copies of one triangle, in the ways files repeat it: by index (OFF), by position with
  // fresh vertices each time (OBJ), and by position in STL. They took 15 s to plan.
  std::string off = "OFF\n3 2000 0\n0 0 0\n1 0 0\n0 1 0\n", obj, stl = "solid s\n";
  for (int i = 0; i < 2000; ++i) {
    off += "3 0 1 2\n";
    obj += "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n";
    stl += "facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n";
  }
  stl += "endsolid s\n";
  for (const auto& [name, text] : {std::pair{"c.off", off}, std::pair{"c.obj", obj}, std::pair{"c.stl", stl}}) {
    const Mesh m = load_mesh(write_temp(name, text));
    EXPECT_EQ(m.triangles.size(), 1u) << name;
    EXPECT_EQ(m.duplicate_triangles, 1999u) << name;
    EXPECT_EQ(m.load_note(), "dropped 1999 duplicate triangles") << name;
  }
  // The same corners in the other order are the other side of a sheet, and stay; a rotation of
  // the same order is the same triangle; a repeated corner is zero area.
  const Mesh sheet =
      load_mesh(write_temp("s.off", "OFF\n3 5 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 2 1\n3 1 2 0\n3 0 0 1\n3 2 0 1\n"));
  EXPECT_EQ(sheet.triangles.size(), 2u);
  EXPECT_EQ(sheet.duplicate_triangles, 2u);
  EXPECT_EQ(sheet.degenerate_triangles, 1u);
  EXPECT_EQ(sheet.load_note(), "dropped 1 zero-area triangle and 2 duplicate triangles");
  EXPECT_EQ(load_mesh(write_temp("t.obj", kTetraObj)).load_note(), "");
}

TEST(MeshFiles, AcceptsTheFormatsVariants) {
  // Comments and counts on the keyword line (OFF), polygons, binary big-endian PLY with
  // per-corner texcoords, negative OBJ indices with UVs.
  const Mesh quad = load_mesh(
      write_temp("q.off", "# a quad\nOFF 4 1 0\n0 0 0\n1 0 0 # corner\n1 1 0\n0 1 0\n4 0 1 2 3 0.5 0.5 0.5\n"));
  EXPECT_EQ(quad.triangles.size(), 2u);
  EXPECT_NEAR(quad.area(), 1.0, 1e-12);
  std::string ply =
      "ply\nformat binary_big_endian 1.0\ncomment made by hand\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nproperty list uchar float texcoord\n"
      "end_header\n";
  auto big = [&](auto v) {
    std::string b;
    put(b, v);
    ply.append(b.rbegin(), b.rend());
  };
  for (float c : {0.f, 0.f, 0.f, 2.f, 0.f, 0.f, 0.f, 2.f, 0.f}) big(c);
  big(std::uint8_t{3});
  for (int i : {0, 1, 2}) big(i);
  big(std::uint8_t{6});
  for (float t : {0.f, 0.f, 1.f, 0.f, 0.f, 1.f}) big(t);
  const Mesh be = load_mesh(write_temp("be.ply", ply));
  EXPECT_NEAR(be.area(), 2.0, 1e-12);
  ASSERT_TRUE(be.has_uvs());
  EXPECT_EQ(be.corner_uvs[1], Eigen::Vector2d(1, 0));
  const Mesh uv = load_mesh(write_temp("uv.obj",
                                       "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\n"
                                       "f -3/-3/1 -2/-2/1 -1/-1/1\n"));
  ASSERT_TRUE(uv.has_uvs());
  EXPECT_EQ(uv.corner_uvs[2], Eigen::Vector2d(0, 1));
}

// The rule compute_corner_normals implements, every pair of faces around a vertex.
std::vector<Eigen::Vector3d> every_pair_normals(const Mesh& m, double crease) {
  std::vector<Eigen::Vector3d> fn(m.triangles.size()), w(m.triangles.size());
  std::vector<std::vector<int>> faces_of(m.positions.size());
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    const auto& tri = m.triangles[t];
    w[t] = (m.positions[tri[1]] - m.positions[tri[0]]).cross(m.positions[tri[2]] - m.positions[tri[0]]);
    fn[t] = w[t].normalized();
    for (int v : tri) faces_of[v].push_back(static_cast<int>(t));
  }
  std::vector<Eigen::Vector3d> out;
  for (std::size_t t = 0; t < m.triangles.size(); ++t)
    for (int v : m.triangles[t]) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (int f : faces_of[v])
        if (fn[f].dot(fn[t]) >= std::cos(crease)) sum += w[f];
      out.push_back(sum.norm() > 0 ? sum.normalized() : fn[t]);
    }
  return out;
}

TEST(MeshFiles, NormalsAroundAManyFacedVertexFollowTheEveryPairRule) {
  // A fan of 600 faces around one vertex (where every pair made loading quadratic): a flat half,
  // whose normals are all alike, and a rough half whose normals straddle the crease angle.
  Mesh fan;
  fan.positions.emplace_back(0, 0, 0);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> height(-1.5, 1.5);
  const int n = 600;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * std::numbers::pi * i / n;
    fan.positions.emplace_back(std::cos(a), std::sin(a), i < n / 2 ? 0.0 : height(rng));
  }
  for (int i = 0; i < n; ++i) fan.triangles.push_back({0, 1 + i, 1 + (i + 1) % n});
  for (double crease : {0.3, 1.0}) {
    compute_corner_normals(fan, crease);
    const auto expected = every_pair_normals(fan, crease);
    ASSERT_EQ(fan.corner_normals.size(), expected.size());
    for (std::size_t c = 0; c < expected.size(); ++c)
      ASSERT_LT((fan.corner_normals[c] - expected[c]).norm(), 1e-9) << "corner " << c << ", crease " << crease;
  }
}

TEST(Mesh, NormalisesIntoTheUnitSphere) {
  Mesh m = load_mesh(write_temp("t.obj", kTetraObj));
  for (auto& p : m.positions) p = 7.0 * p + Eigen::Vector3d(3, -2, 5);
  const double radius = normalise_to_unit_sphere(m);
  EXPECT_NEAR(radius, 7.0 * std::sqrt(0.75), 1e-12);
  double far = 0.0;
  for (const auto& p : m.positions) far = std::max(far, p.norm());
  EXPECT_NEAR(far, 1.0, 1e-12);
}

TEST(Mesh, ProceduralShapesAreClosedWithOutwardNormals) {
  const Mesh sphere = make_sphere(3);
  EXPECT_EQ(sphere.triangles.size(), 20u * 64u);
  EXPECT_EQ(euler_characteristic(sphere), 2);
  for (std::size_t t = 0; t < sphere.triangles.size(); ++t)
    for (int c = 0; c < 3; ++c) {
      const Eigen::Vector3d& p = sphere.positions[sphere.triangles[t][c]];
      EXPECT_NEAR(p.norm(), 1.0, 1e-12);
      EXPECT_GT(sphere.corner_normals[3 * t + c].dot(p), 0.999);
    }
  const Mesh torus = make_torus(1.0, 0.4, 32, 16);
  EXPECT_EQ(euler_characteristic(torus), 0);
  for (std::size_t t = 0; t < torus.triangles.size(); ++t)
    for (int c = 0; c < 3; ++c) {
      const Eigen::Vector3d& p = torus.positions[torus.triangles[t][c]];
      const Eigen::Vector3d ring = Eigen::Vector3d(p.x(), p.y(), 0).normalized();
      EXPECT_GT(torus.corner_normals[3 * t + c].dot((p - ring).normalized()), 0.99);
    }
}

}  // namespace
}  // namespace gonio::geometry
