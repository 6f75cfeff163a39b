// The mesh fuzz target's corpus (tests/fuzz/corpus/mesh), replayed: each input, as the fuzz target
// reads it (first byte: the format), loads or is refused with a MeshError naming the file —
// never another exception — and what loads is a well-formed mesh.

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "gonio/geometry/mesh.h"

namespace gonio::geometry {
namespace {

namespace fs = std::filesystem;

TEST(MeshCorpus, EveryInputLoadsOrIsRefusedByName) {
  const fs::path corpus = GONIO_FUZZ_CORPUS_DIR "/mesh";
  ASSERT_TRUE(fs::is_directory(corpus)) << corpus;
  const char* const extensions[] = {".off", ".ply", ".obj", ".stl"};
  const fs::path dir = fs::temp_directory_path() / ("gonio-mesh-corpus-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  int inputs = 0, loaded = 0, refused = 0;
  for (const auto& entry : fs::directory_iterator(corpus)) {
    std::ifstream in(entry.path(), std::ios::binary);
    const std::string data((std::istreambuf_iterator<char>(in)), {});
    if (data.empty()) continue;
    ++inputs;
    const fs::path file = dir / ("input" + std::string(extensions[static_cast<unsigned char>(data[0]) & 3]));
    std::ofstream(file, std::ios::binary).write(data.data() + 1, static_cast<std::streamsize>(data.size() - 1));
    try {
      const Mesh m = load_mesh(file);
      ++loaded;
      EXPECT_FALSE(m.triangles.empty()) << entry.path();
      EXPECT_EQ(m.corner_normals.size(), 3 * m.triangles.size()) << entry.path();
      for (const auto& t : m.triangles)
        for (int v : t) ASSERT_TRUE(v >= 0 && v < static_cast<int>(m.positions.size())) << entry.path();
      for (const auto& p : m.positions) ASSERT_TRUE(p.allFinite()) << entry.path();
    } catch (const MeshError& e) {
      ++refused;
      EXPECT_EQ(std::string(e.what()).rfind("mesh '" + file.string() + "'", 0), 0u) << entry.path() << ": " << e.what();
    }
  }
  fs::remove_all(dir);
  EXPECT_GE(inputs, 50);
  EXPECT_GT(loaded, 0);
  EXPECT_GT(refused, 0);
  std::cout << "[ corpus   ] " << inputs << " inputs: " << loaded << " loaded, " << refused << " refused\n";
}

}  // namespace
}  // namespace gonio::geometry
