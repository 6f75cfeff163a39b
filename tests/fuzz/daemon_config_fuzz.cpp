// Fuzz target of goniod's TOML files (libFuzzer): the first byte picks the reader, the daemon
// configuration (DaemonConfig::parse) or a scan spec (ScanSpec::parse); the rest is the file.
// Every input must be accepted or refused with ConfigError naming the file; anything else (a
// crash, a sanitizer report, a hang, another exception) is a finding. Build and run (docs/tool.md,
// "Fuzzing"):
//   build-fuzz/tests/daemon_config_fuzz -runs=1000000 -max_len=4096 -dict=tests/fuzz/toml.dict
//   tests/fuzz/corpus/daemon_config
// tests/fuzz/corpus_test.cpp replays the committed corpus in every test run.

#include <cstdint>
#include <string>

#include "gonio/daemon/daemon_config.h"
#include "gonio/daemon/scan_spec.h"
#include "gonio/device/rig_config.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
  try {
    if (data[0] & 1)
      (void)gonio::daemon::ScanSpec::parse(text, "fuzz.toml", "/nonexistent");
    else
      (void)gonio::daemon::DaemonConfig::parse(text, "fuzz.toml", "/nonexistent");
  } catch (const gonio::base::ConfigError&) {
    // A refusal with its message is a correct answer to a broken file.
  }
  return 0;
}
