// Fuzz target of the mesh loader (libFuzzer): the first byte picks the format (OFF, PLY, OBJ,
// STL), the rest is the file. Every input must load or be refused with MeshError, in time and
// memory bounded by its size; anything else (a crash, a sanitizer report, a hang, another
// exception) is a finding. Build and run (docs/tool.md, "Fuzzing"):
//   CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DGONIO_FUZZ=ON && cmake --build build-fuzz --target
//   mesh_fuzz build-fuzz/tests/mesh_fuzz -runs=1000000 -max_len=4096 tests/fuzz/corpus/mesh
// tests/geometry/mesh_corpus_test.cpp replays the committed corpus in every test run.

#include <unistd.h>

#include <cstdint>
#include <fstream>
#include <string>

#include "gonio/geometry/mesh.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  static const char* const kExtensions[] = {".off", ".ply", ".obj", ".stl"};
  static const std::string stem = "/dev/shm/gonio-mesh-fuzz-" + std::to_string(::getpid());
  const std::string path = stem + kExtensions[data[0] & 3];
  std::ofstream(path, std::ios::binary)
      .write(reinterpret_cast<const char*>(data + 1), static_cast<std::streamsize>(size - 1));
  try {
    const gonio::geometry::Mesh mesh = gonio::geometry::load_mesh(path);
    (void)mesh;
  } catch (const gonio::geometry::MeshError&) {
    // A refusal with its message is a correct answer to a broken file.
  }
  return 0;
}
