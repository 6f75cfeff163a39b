// Fuzz target of JSON view files (libFuzzer): the input is a views file, read as `gonio replay`
// and `gonio pixel --replay` read theirs (parse_views, then each view's vectors). Every input
// must be accepted or refused with std::invalid_argument; anything else (a crash, a sanitizer
// report, a hang, another exception) is a finding. Build and run (docs/tool.md, "Fuzzing"):
//   build-fuzz/tests/views_fuzz -runs=1000000 -max_len=4096 -dict=tests/fuzz/json.dict tests/fuzz/corpus/views
// tests/fuzz/corpus_test.cpp replays the committed corpus in every test run.

#include <cstdint>
#include <stdexcept>
#include <string>

#include "gonio/base/input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const nlohmann::json views = gonio::base::parse_views(text, "fuzz.json", {"camera", "light"});
    for (const auto& v : views) {
      (void)gonio::base::unit_direction(gonio::base::read_vec(v["camera"], "camera"), "camera");
      (void)gonio::base::unit_direction(gonio::base::read_vec(v["light"], "light"), "light");
    }
  } catch (const std::invalid_argument&) {
    // A refusal with its message is a correct answer to a broken file.
  }
  return 0;
}
