// Fuzz target of the rig file (libFuzzer): the input is a rig file's text, read as the drivers
// read it (RigConfig::parse) and as the simulator reads its [sim] table (SimConfig::parse).
// Every input must be accepted or refused with ConfigError naming the file; anything else (a
// crash, a sanitizer report, a hang, another exception) is a finding. Build and run (docs/tool.md,
// "Fuzzing"):
//   build-fuzz/tests/rig_config_fuzz -runs=1000000 -max_len=4096 -dict=tests/fuzz/toml.dict
//   tests/fuzz/corpus/rig_config
// tests/fuzz/corpus_test.cpp replays the committed corpus in every test run.

#include <cstdint>
#include <string>

#include "gonio/device/rig_config.h"
#include "gonio/sim/sim_config.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    (void)gonio::drivers::RigConfig::parse(text, "fuzz.toml");
  } catch (const gonio::base::ConfigError&) {
    // A refusal with its message is a correct answer to a broken file.
  }
  try {
    (void)gonio::sim::SimConfig::parse(text, "fuzz.toml");
  } catch (const gonio::base::ConfigError&) {
  }
  return 0;
}
