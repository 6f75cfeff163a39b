// Fuzz target of gonio-sim's Modbus request handling (libFuzzer): the input is the byte stream
// of one client connection to a fresh simulator of config/sim.toml, answered as a socket's would
// be (SimServer::exchange: MBAP framing, every function code, the simulated drives). Every input
// must be answered, or end in a closed connection; anything else (a crash, a sanitizer report,
// a hang, an exception) is a finding. Build and run (docs/tool.md, "Fuzzing"):
//   build-fuzz/tests/sim_modbus_fuzz -runs=1000000 -max_len=1024 tests/fuzz/corpus/sim_modbus
// tests/fuzz/corpus_test.cpp replays the committed corpus in every test run.

#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "gonio/base/log.h"
#include "gonio/sim/sim_server.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const gonio::drivers::RigConfig rig = [] {
    gonio::base::set_log_level("off");
    return gonio::drivers::RigConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  }();
  // Time runs fast, so that the moves an input starts get somewhere while it is answered.
  gonio::sim::SimServer server(rig, gonio::sim::SimOptions{0, 1e3, ""});
  const auto e = server.exchange(std::string_view(reinterpret_cast<const char*>(data), size));
  if (e.closed && e.why.empty()) std::abort();         // a closed connection always says why
  if (!e.closed && e.incomplete >= 260) std::abort();  // at most one request (260 bytes) waits
  return 0;
}
