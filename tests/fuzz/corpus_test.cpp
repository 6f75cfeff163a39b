// The fuzz targets' corpora (tests/fuzz/corpus/<target>), replayed as ordinary tests: each
// input, read as its fuzz target reads it, is accepted or refused as the reader promises (the
// documented exception, a message naming the file) and never otherwise. The mesh corpus is
// replayed by planner_tests (mesh_corpus_test.cpp).

#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <string>

#include <gtest/gtest.h>

#include "gonio/base/input.h"
#include "gonio/base/log.h"
#include "gonio/daemon/daemon_config.h"
#include "gonio/daemon/scan_spec.h"
#include "gonio/device/rig_config.h"
#include "gonio/sim/sim_config.h"
#include "gonio/sim/sim_server.h"

namespace gonio {
namespace {

namespace fs = std::filesystem;

struct Tally {
  int inputs = 0, accepted = 0, refused = 0;
};

// Calls `read` on every input of a corpus; it returns true where the input was accepted, false
// where refused (having checked the refusal itself).
Tally replay(const std::string& name, const std::function<bool(const std::string&, const fs::path&)>& read) {
  const fs::path corpus = fs::path(GONIO_FUZZ_CORPUS_DIR) / name;
  Tally t;
  EXPECT_TRUE(fs::is_directory(corpus)) << corpus;
  if (!fs::is_directory(corpus)) return t;
  for (const auto& entry : fs::directory_iterator(corpus)) {
    std::ifstream in(entry.path(), std::ios::binary);
    const std::string data((std::istreambuf_iterator<char>(in)), {});
    ++t.inputs;
    (read(data, entry.path()) ? t.accepted : t.refused) += 1;
  }
  std::cout << "[ corpus   ] " << name << ": " << t.inputs << " inputs: " << t.accepted << " accepted, " << t.refused
            << " refused\n";
  return t;
}

// A ConfigError's message: "fuzz.toml:LINE: ..." or "fuzz.toml: ...".
::testing::AssertionResult NamesTheFile(const std::string& message) {
  if (message.rfind("fuzz.toml:", 0) == 0) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "'" << message << "' does not begin with the file's name";
}

TEST(FuzzCorpus, RigFilesAreReadOrRefusedByFileAndLine) {
  const Tally t = replay("rig_config", [](const std::string& text, const fs::path& input) {
    bool accepted = true;
    try {
      const drivers::RigConfig rig = drivers::RigConfig::parse(text, "fuzz.toml");
      EXPECT_GE(rig.axes.size(), 4u) << input;  // one of each role at least
    } catch (const gonio::base::ConfigError& e) {
      EXPECT_TRUE(NamesTheFile(e.what())) << input;
      accepted = false;
    }
    try {
      (void)sim::SimConfig::parse(text, "fuzz.toml");
    } catch (const gonio::base::ConfigError& e) {
      EXPECT_TRUE(NamesTheFile(e.what())) << input;
    }
    return accepted;
  });
  EXPECT_GE(t.inputs, 20);
  EXPECT_GT(t.accepted, 0);
  EXPECT_GT(t.refused, 0);
}

TEST(FuzzCorpus, DaemonFilesAndScanSpecsAreReadOrRefusedByFileAndLine) {
  const Tally t = replay("daemon_config", [](const std::string& data, const fs::path& input) {
    if (data.empty()) return false;
    const std::string text = data.substr(1);
    try {
      if (data[0] & 1)
        (void)daemon::ScanSpec::parse(text, "fuzz.toml", "/nonexistent");
      else
        (void)daemon::DaemonConfig::parse(text, "fuzz.toml", "/nonexistent");
      return true;
    } catch (const gonio::base::ConfigError& e) {
      EXPECT_TRUE(NamesTheFile(e.what())) << input;
      return false;
    }
  });
  EXPECT_GE(t.inputs, 20);
  EXPECT_GT(t.accepted, 0);
  EXPECT_GT(t.refused, 0);
}

TEST(FuzzCorpus, ViewFilesAreReadOrRefusedByName) {
  const Tally t = replay("views", [](const std::string& text, const fs::path& input) {
    try {
      const nlohmann::json views = gonio::base::parse_views(text, "fuzz.json", {"camera", "light"});
      EXPECT_FALSE(views.empty()) << input;
      for (const auto& v : views) {
        const Eigen::Vector3d c = gonio::base::unit_direction(gonio::base::read_vec(v["camera"], "camera"), "camera");
        const Eigen::Vector3d l = gonio::base::unit_direction(gonio::base::read_vec(v["light"], "light"), "light");
        EXPECT_NEAR(c.norm(), 1.0, 1e-12) << input;
        EXPECT_NEAR(l.norm(), 1.0, 1e-12) << input;
      }
      return true;
    } catch (const std::invalid_argument& e) {
      const std::string m = e.what();
      // The reader names the file; a view's vector is named by the caller (here "camera"/"light").
      EXPECT_TRUE(m.find("fuzz.json") != std::string::npos || m.rfind("camera", 0) == 0 || m.rfind("light", 0) == 0)
          << input << ": " << m;
      return false;
    }
  });
  EXPECT_GE(t.inputs, 20);
  EXPECT_GT(t.accepted, 0);
  EXPECT_GT(t.refused, 0);
}

// Each input: one connection's bytes to a fresh simulator. Answered ones get whole Modbus TCP
// frames back; a closed one says why; at most one incomplete request waits.
TEST(FuzzCorpus, SimulatorAnswersOrClosesEveryByteStream) {
  gonio::base::set_log_level("warn");
  const drivers::RigConfig rig = drivers::RigConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  int frames = 0;
  const Tally t = replay("sim_modbus", [&](const std::string& data, const fs::path& input) {
    sim::SimServer server(rig, sim::SimOptions{0, 1e3, ""});
    const auto e = server.exchange(data);
    EXPECT_LT(e.incomplete, 260u) << input;
    if (e.closed) {
      EXPECT_FALSE(e.why.empty()) << input;
    }
    // The answers are MBAP frames end to end: each length field covers its unit and PDU.
    std::size_t at = 0;
    while (at + 7 <= e.answers.size()) {
      const std::size_t length =
          (static_cast<unsigned char>(e.answers[at + 4]) << 8) | static_cast<unsigned char>(e.answers[at + 5]);
      EXPECT_GE(length, 3u) << input;
      at += 6 + length;
      ++frames;
    }
    EXPECT_EQ(at, e.answers.size()) << input;
    return !e.closed;
  });
  gonio::base::set_log_level("info");
  EXPECT_GE(t.inputs, 20);
  EXPECT_GT(t.accepted, 0);
  EXPECT_GT(t.refused, 0);
  EXPECT_GT(frames, t.inputs);
}

}  // namespace
}  // namespace gonio
