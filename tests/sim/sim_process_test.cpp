// gonio-sim as a process: its readiness line, and a standard Modbus client (Debian's mbpoll)
// reading what gonio's driver did to it.

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <regex>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "gonio/motion/gantry.h"

namespace gonio::drivers {
namespace {

// Starts gonio-sim and reads its first line, which it prints once it accepts connections.
struct SimProcess {
  pid_t pid = -1;
  int port = 0;
  std::string first_line;
  explicit SimProcess(const std::string& target_log = "/dev/null", const std::string& gige_serial = "") {
    int out[2];
    if (pipe(out) != 0) return;
    pid = fork();
    if (pid == 0) {
      dup2(out[1], STDOUT_FILENO);
      close(out[0]);
      close(out[1]);
      const char* sim = GONIO_SIM_BINARY;
      const char* base[] = {sim,
                            "--config",
                            GONIO_SOURCE_DIR "/config/sim.toml",
                            "--port",
                            "0",
                            "--time-scale",
                            "100",
                            "--target-log",
                            target_log.c_str()};
      std::vector<char*> argv;
      for (const char* a : base) argv.push_back(const_cast<char*>(a));
      if (!gige_serial.empty()) {
        argv.push_back(const_cast<char*>("--gige"));
        argv.push_back(const_cast<char*>(gige_serial.c_str()));
      }
      argv.push_back(nullptr);
      execv(sim, argv.data());
      _exit(127);
    }
    close(out[1]);
    char c;
    while (read(out[0], &c, 1) == 1 && c != '\n') first_line += c;
    close(out[0]);
    std::smatch m;
    if (std::regex_search(first_line, m, std::regex("listening on 127\\.0\\.0\\.1:([0-9]+)"))) port = std::stoi(m[1]);
  }
  ~SimProcess() {
    if (pid > 0) {
      kill(pid, SIGTERM);
      int status = 0;
      waitpid(pid, &status, 0);
    }
  }
};

// Runs a command line; its exit code and what it printed (stdout and stderr).
struct Ran {
  int code = -1;
  std::string out;
};
Ran run(const std::string& cmd) {
  Ran r;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  char buf[512];
  while (p && fgets(buf, sizeof buf, p)) r.out += buf;
  const int status = p ? pclose(p) : -1;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

TEST(GonioSim, SpeaksStandardModbus) {
  SimProcess sim;
  ASSERT_GT(sim.port, 0) << "first line: " << sim.first_line;
  RigConfig rig = RigConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  rig.connection.port = sim.port;
  Gantry g(rig);
  g.connect();
  g.home();
  // The light arm homes to 45 deg = 45000 counts: its actual position, registers 2-3, high word
  // first; its status word (register 9) says enabled, homed, in position.
  const std::string out =
      run("mbpoll -m tcp -a 4 -p " + std::to_string(sim.port) + " -t 4:hex -0 -r 2 -c 2 -1 127.0.0.1").out;
  EXPECT_NE(out.find("[2]: \t0x0000"), std::string::npos) << out;
  EXPECT_NE(out.find("[3]: \t0xAFC8"), std::string::npos) << out;
  const std::string status =
      run("mbpoll -m tcp -a 4 -p " + std::to_string(sim.port) + " -t 4 -0 -r 9 -1 127.0.0.1").out;
  EXPECT_NE(status.find("[9]: \t11"), std::string::npos) << status;  // bits 0, 1, 3
}

// Its limits as a peer are options; a value that cannot work is refused, naming the option.
TEST(GonioSim, RefusesServingLimitsThatCannotWork) {
  const std::string sim = std::string(GONIO_SIM_BINARY) + " --config " GONIO_SOURCE_DIR "/config/sim.toml --port 0 ";
  Ran r = run(sim + "--max-connections 0");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("--max-connections: Value 0 not in range 1 to 65536"), std::string::npos) << r.out;
  r = run(sim + "--request-timeout 0");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("--request-timeout: Value 0 not in range"), std::string::npos) << r.out;
  r = run(sim + "--idle-timeout x");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("--idle-timeout"), std::string::npos) << r.out;
}

// `gonio rig` through the real drivers against the simulator: exit codes and messages.
TEST(GonioRig, ControlsTheSimulatedGantry) {
  const std::string log = ::testing::TempDir() + "gonio-sim-targets.log";
  std::remove(log.c_str());
  SimProcess sim(log);
  ASSERT_GT(sim.port, 0) << "first line: " << sim.first_line;
  const std::string rig = std::string(GONIO_BINARY) + " rig --config " GONIO_SOURCE_DIR "/config/sim.toml --port " +
                          std::to_string(sim.port) + " ";
  auto code = [](const std::string& cmd, std::string* out = nullptr) {
    const Ran r = run(cmd);
    if (out) *out = r.out;
    return r.code;
  };
  std::string out;
  EXPECT_EQ(code(rig + "move --camera 1,0,0.3 --light 0,1,0.5", &out), 1);
  EXPECT_NE(out.find("not homed"), std::string::npos) << out;
  EXPECT_EQ(code(rig + "home", &out), 0) << out;
  EXPECT_EQ(code(rig + "move --camera 1,0.2,0.3 --light 0.5,1,0.8", &out), 0) << out;
  EXPECT_EQ(code(rig + "jog camera_arm 200", &out), 1);
  EXPECT_NE(out.find("beyond the soft limits"), std::string::npos) << out;
  EXPECT_EQ(code(rig + "jog elbow 2", &out), 1);
  EXPECT_NE(out.find("no axis 'elbow'"), std::string::npos) << out;
  EXPECT_EQ(code(rig + "estop", &out), 0) << out;
  EXPECT_EQ(code(rig + "jog turntable 1", &out), 1);
  EXPECT_NE(out.find("e-stopped"), std::string::npos) << out;
  EXPECT_EQ(code(rig + "status", &out), 1);  // e-stopped axes are a fault to report
  EXPECT_EQ(code(rig + "clear", &out), 0) << out;
  EXPECT_EQ(code(rig + "jog turntable 1", &out), 0) << out;
  // Two moves of four axes reached the wire, each target within its axis's soft limits.
  const RigConfig config = RigConfig::load(GONIO_SOURCE_DIR "/config/sim.toml");
  std::ifstream in(log);
  std::string name;
  int unit = 0;
  long long counts = 0, lines = 0;
  while (in >> name >> unit >> counts) {
    ++lines;
    for (const auto& a : config.axes)
      if (a.unit == unit) {
        EXPECT_EQ(a.name, name);
        EXPECT_GE(counts / a.counts_per_radian, a.soft_min - 1e-9);
        EXPECT_LE(counts / a.counts_per_radian, a.soft_max + 1e-9);
      }
  }
  EXPECT_EQ(lines, 8);
}

// `gonio rig` reads its numbers strictly and says what is wrong with one; a refused number moves
// nothing. A direction is scaled safely: 1e308,0,0 is the x axis, not the origin.
TEST(GonioRig, ParsesNumbersStrictlyAndScalesDirections) {
  SimProcess sim;
  ASSERT_GT(sim.port, 0) << "first line: " << sim.first_line;
  const std::string rig = std::string(GONIO_BINARY) + " rig --config " GONIO_SOURCE_DIR "/config/sim.toml --port " +
                          std::to_string(sim.port) + " ";
  ASSERT_EQ(run(rig + "home").code, 0);
  const Ran plain = run(rig + "move --camera 1,0,0 --light 0,1,0.5");
  ASSERT_EQ(plain.code, 0) << plain.out;
  const std::string pose = plain.out.substr(plain.out.find("camera at"));
  for (const char* camera : {"1e308,0,0", "1e-320,0,0", "+1.7e308,0,0"}) {
    const Ran r = run(rig + "move --camera " + camera + " --light 0,1e300,5e299");
    EXPECT_EQ(r.code, 0) << camera << ": " << r.out;
    EXPECT_EQ(r.out.find("from its arm's pivot"), std::string::npos) << camera << ": " << r.out;
    EXPECT_NE(r.out.find(pose), std::string::npos) << camera << ": " << r.out;
  }
  const std::string before = run(rig + "status").out;
  auto refused = [&](const std::string& args, const std::string& says) {
    const Ran r = run(rig + args);
    EXPECT_NE(r.code, 0) << args << ": " << r.out;
    EXPECT_NE(r.out.find(says), std::string::npos) << args << ": " << r.out;
  };
  const std::string delta = "gonio: error: jog turntable DELTA (degrees): ";
  refused("jog turntable ''", delta + "'' is not a finite number: it is empty");
  refused("jog turntable 0x10", delta + "'0x10' is not a finite number: hexadecimal is not accepted");
  refused("jog turntable -inf", delta + "'-inf' is not a finite number: infinity and NaN are not accepted");
  refused("jog turntable -- -inf", delta + "'-inf' is not a finite number: infinity and NaN are not accepted");
  refused("jog turntable nan", delta + "'nan' is not a finite number: infinity and NaN are not accepted");
  refused("jog turntable 1e400", delta + "'1e400' is not a finite number: it is out of range of a double");
  refused("jog turntable 5deg", delta + "'5deg' is not a finite number: 'deg' follows the number 5");
  refused("jog turntable", "DELTA (the jog's degrees) is required");
  refused("jog turntable 1 2", "not expected: 2");
  refused("move --camera 0,0,0 --light 0,1,0.5", "--camera 0,0,0 is zero: it has no direction");
  refused("move --camera 1,0,0 --light 0,-0,0", "--light 0,-0,0 is zero: it has no direction");
  refused("move --camera 0x10,0,0 --light 0,1,0.5",
          "--camera: '0x10' is not a finite number: hexadecimal is not accepted");
  refused("move --camera 1e400,0,0 --light 0,1,0.5", "--camera: '1e400' is not a finite number: it is out of range");
  refused("move --camera 1,0,0 --light 0,1,inf", "--light: 'inf' is not a finite number: infinity and NaN");
  EXPECT_EQ(run(rig + "status").out, before) << "a refused number moved the rig";
  // CLI11 alone would take "-.5" for an option; it is half a degree back.
  const Ran back = run(rig + "jog turntable -.5");
  EXPECT_EQ(back.code, 0) << back.out;
  EXPECT_NE(back.out.find("-0.500 deg"), std::string::npos) << back.out;
}

// Frames of the simulated rig: the virtual camera renders the configured scene at the gantry's
// pose, lit by the virtual light at the light arm.
TEST(GonioRig, CapturesFramesAndHdrAtThePose) {
  SimProcess sim;
  ASSERT_GT(sim.port, 0) << "first line: " << sim.first_line;
  const std::string rig = std::string(GONIO_BINARY) + " rig --config " GONIO_SOURCE_DIR "/config/sim.toml --port " +
                          std::to_string(sim.port) + " ";
  auto run_ok = [](const std::string& cmd) {
    const Ran r = run(cmd);
    return std::pair{r.code == 0, r.out};
  };
  ASSERT_TRUE(run_ok(rig + "home").first);
  ASSERT_TRUE(run_ok(rig + "move --camera 1,-0.3,0.4 --light 0.6,0.6,0.8").first);
  const std::string dir = ::testing::TempDir();
  auto [ok, out] = run_ok(rig + "capture --out " + dir + "lit.png");
  if (!ok && out.find("no headless OpenGL") != std::string::npos) GTEST_SKIP() << out;
  ASSERT_TRUE(ok) << out;
  ASSERT_TRUE(run_ok(rig + "capture --dark --out " + dir + "dark.png").first);
  auto meta = [&](const std::string& name) {
    std::ifstream in(dir + name);
    std::string text((std::istreambuf_iterator<char>(in)), {});
    return text;
  };
  auto number = [](const std::string& json, const std::string& key) {
    std::smatch m;
    std::regex_search(json, m, std::regex("\"" + key + "\": ([-0-9.e]+)"));
    return m.empty() ? NAN : std::stod(m[1]);
  };
  const std::string lit = meta("lit.json"), dark = meta("dark.json");
  EXPECT_NEAR(number(dark, "mean_value"), 64.0, 2.0);  // the black level
  EXPECT_GT(number(lit, "mean_value"), number(dark, "mean_value") + 30.0);
  EXPECT_DOUBLE_EQ(number(lit, "exposure_s"), 0.02);
  EXPECT_NE(lit.find("\"light_on\": true"), std::string::npos);
  EXPECT_NE(dark.find("\"light_on\": false"), std::string::npos);
  ASSERT_TRUE(run_ok(rig + "capture --hdr --out " + dir + "hdr.exr").first);
  EXPECT_GT(number(meta("hdr.json"), "valid_fraction"), 0.2);
  const auto [refused, message] = run_ok(rig + "capture --out " + dir + "x.jpg");
  EXPECT_FALSE(refused);
  EXPECT_NE(message.find("--out must name a .png file"), std::string::npos) << message;

  // A colour camera: its mosaic is written demosaiced, a 16-bit RGB PNG, and an RGB EXR.
  std::ifstream in(GONIO_SOURCE_DIR "/config/sim.toml");
  std::string text((std::istreambuf_iterator<char>(in)), {});
  text.replace(text.find("format = \"Mono16\""), 17, "format = \"BayerRG16\"");
  const std::string colour_rig = dir + "colour-rig.toml";
  std::ofstream(colour_rig) << text;
  const std::string colour =
      std::string(GONIO_BINARY) + " rig --config " + colour_rig + " --port " + std::to_string(sim.port) + " ";
  ASSERT_TRUE(run_ok(colour + "capture --out " + dir + "colour.png").first);
  std::ifstream png(dir + "colour.png", std::ios::binary);
  std::string header(26, '\0');
  png.read(header.data(), 26);
  EXPECT_EQ(header[24], 16) << "bit depth";
  EXPECT_EQ(header[25], 2) << "colour type RGB";
  EXPECT_NE(meta("colour.json").find("\"format\": \"BayerRG16\""), std::string::npos);
  EXPECT_NE(meta("colour.json").find("\"demosaiced\": true"), std::string::npos);
  ASSERT_TRUE(run_ok(colour + "capture --hdr --out " + dir + "colour.exr").first);
  EXPECT_GT(number(meta("colour.json"), "valid_fraction"), 0.2);
  std::ifstream exr(dir + "colour.exr", std::ios::binary);
  const std::string exr_bytes((std::istreambuf_iterator<char>(exr)), {});
  EXPECT_NE(exr_bytes.find(std::string("channels\0chlist\0", 16)), std::string::npos);
  EXPECT_NE(exr_bytes.find(std::string("R\0", 2)), std::string::npos);
  EXPECT_EQ(exr_bytes.find(std::string("\0Y\0", 3)), std::string::npos) << "no grey plane";

  // An 8-bit camera's response curve, recovered on the rig, then applied to its HDR brackets.
  std::string eight = text;
  eight.replace(eight.find("format = \"BayerRG16\""), 20, "format = \"Mono8\"\nresponse = \"response.json\"");
  const std::string eight_rig = dir + "mono8-rig.toml";
  std::ofstream(eight_rig) << eight;
  const std::string mono8 =
      std::string(GONIO_BINARY) + " rig --config " + eight_rig + " --port " + std::to_string(sim.port) + " ";
  const auto [calibrated, said] = run_ok(mono8 + "response --out " + dir + "response.json");
  ASSERT_TRUE(calibrated) << said;
  std::ifstream curve_file(dir + "response.json");
  const nlohmann::json curve = nlohmann::json::parse(curve_file);
  EXPECT_EQ(curve["format"], "Mono8");
  ASSERT_EQ(curve["response"].size(), 256u);
  // The virtual sensor is linear: above its black level (4 of 255) the curve rises in proportion.
  const double r60 = curve["response"][60], r120 = curve["response"][120], r240 = curve["response"][240];
  EXPECT_NEAR((r120 - r60) / (r240 - r120), 60.0 / 120.0, 0.1);
  const auto [merged, merge_said] = run_ok(mono8 + "capture --hdr --out " + dir + "mono8.exr");
  ASSERT_TRUE(merged) << merge_said;
  EXPECT_NE(meta("mono8.json").find("response.json"), std::string::npos);
  EXPECT_GT(number(meta("mono8.json"), "valid_fraction"), 0.2);
  // A curve made for other frames is refused by name.
  std::string wrong = text + "";
  wrong.replace(wrong.find("format = \"BayerRG16\""), 20, "format = \"BayerRG16\"\nresponse = \"response.json\"");
  std::ofstream(dir + "wrong-rig.toml") << wrong;
  const auto [refused_curve, why] =
      run_ok(std::string(GONIO_BINARY) + " rig --config " + dir + "wrong-rig.toml --port " + std::to_string(sim.port) +
             " capture --hdr --out " + dir + "wrong.exr");
  EXPECT_FALSE(refused_curve);
  EXPECT_NE(why.find("is for Mono8 frames; the camera gives BayerRG16"), std::string::npos) << why;
}

// gonio-sim's camera over GigE Vision, captured by `gonio rig capture` through Aravis: lit at the
// pose the gantry went to, dark when the simulated lamp is off.
TEST(GonioRig, CapturesFromTheSimulatorsGigECamera) {
  const std::string serial = "GONIOP" + std::to_string(getpid());
  SimProcess sim("/dev/null", serial);
  ASSERT_GT(sim.port, 0) << "first line: " << sim.first_line;
  const std::string dir = ::testing::TempDir();
  std::ifstream in(GONIO_SOURCE_DIR "/config/sim.toml");
  std::string text((std::istreambuf_iterator<char>(in)), {});
  const std::string virtual_camera = "driver = \"virtual\"          # virtual | aravis";
  ASSERT_NE(text.find(virtual_camera), std::string::npos);
  text.replace(text.find(virtual_camera), virtual_camera.size(),
               "driver = \"aravis\"\nid = \"Aravis-Fake-" + serial + "\"  #");
  const std::string gige_rig = dir + "gige-rig.toml";
  std::ofstream(gige_rig) << text;
  const std::string rig =
      std::string(GONIO_BINARY) + " rig --config " + gige_rig + " --port " + std::to_string(sim.port) + " ";
  ASSERT_EQ(run(rig + "home").code, 0);
  ASSERT_EQ(run(rig + "move --camera 1,-0.3,0.4 --light 0.6,0.6,0.8").code, 0);
  const Ran lit = run(rig + "capture --out " + dir + "gige-lit.png");
  if (lit.code != 0 && lit.out.find("no headless OpenGL") != std::string::npos) GTEST_SKIP() << lit.out;
  ASSERT_EQ(lit.code, 0) << lit.out;
  const Ran dark = run(rig + "capture --dark --out " + dir + "gige-dark.png");
  ASSERT_EQ(dark.code, 0) << dark.out;
  auto mean = [&](const std::string& name) {
    std::ifstream json(dir + name);
    const std::string t((std::istreambuf_iterator<char>(json)), {});
    std::smatch m;
    std::regex_search(t, m, std::regex("\"mean_value\": ([-0-9.e]+)"));
    return m.empty() ? NAN : std::stod(m[1]);
  };
  EXPECT_NEAR(mean("gige-dark.json"), 64.0, 2.0);
  EXPECT_GT(mean("gige-lit.json"), mean("gige-dark.json") + 30.0);
  std::ifstream json(dir + "gige-lit.json");
  const std::string t((std::istreambuf_iterator<char>(json)), {});
  EXPECT_NE(t.find("aravis Aravis-Fake-" + serial), std::string::npos) << t;
}

}  // namespace
}  // namespace gonio::drivers
