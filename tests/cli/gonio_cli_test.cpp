// The `gonio` tool as a user runs it: a real process, real files, exit codes and messages.

#include <sys/wait.h>
#include <unistd.h>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "../test_support.h"

namespace {

using gonio::test::Contains;
using gonio::test::write_temp;
using nlohmann::json;

struct Result {
  int code = -1;
  std::string out, err;
};

Result gonio(const std::string& args) {
  const auto err_path = write_temp("stderr.txt", "");
  const std::string cmd = std::string(GONIO_BINARY) + " " + args + " 2>" + err_path.string();
  Result r;
  FILE* p = popen(cmd.c_str(), "r");
  std::array<char, 4096> buf{};
  while (std::fgets(buf.data(), buf.size(), p)) r.out += buf.data();
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream e(err_path);
  r.err.assign(std::istreambuf_iterator<char>(e), {});
  return r;
}

json read_json(const std::filesystem::path& p) {
  std::ifstream in(p);
  return json::parse(in);
}

int lines(const std::string& s) {
  return static_cast<int>(std::count(s.begin(), s.end(), '\n'));
}

TEST(GonioCli, PlanWritesTheDocumentedJson) {
  const auto out = write_temp("plan.json", "");
  const Result r = gonio("plan --mesh sphere --atlas 32 --views 3 --json " + out.string());
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(lines(r.out), 2 + 3);  // header, column names, one row per view
  const json j = read_json(out);
  ASSERT_EQ(j["views"].size(), 3u);
  for (const auto& v : j["views"]) {
    for (const char* key : {"camera", "light", "gain", "rank_fraction", "seen_fraction", "median_log10_cov",
                            "plan_seconds", "evaluations"})
      EXPECT_TRUE(v.contains(key)) << key;
    double norm = 0.0, total = 0.0;
    for (double c : v["camera"]) norm += c * c;
    EXPECT_NEAR(std::sqrt(norm), 3.0, 1e-9);
    ASSERT_EQ(v["rank_fraction"].size(), 5u);
    for (double f : v["rank_fraction"]) total += f;
    EXPECT_NEAR(total, 1.0, 1e-12);
    EXPECT_GE(v["evaluations"].get<int>(), 2000);
    EXPECT_GT(v["gain"].get<double>(), 0.0);
  }
}

TEST(GonioCli, ReplayOfAPlanReproducesItsMetrics) {
  const auto planned = write_temp("plan.json", "");
  ASSERT_EQ(gonio("plan --mesh torus --atlas 48 --views 4 --seed 2 --json " + planned.string()).code, 0);
  const auto replayed = write_temp("replay.json", "");
  const Result r =
      gonio("replay --mesh torus --atlas 48 --views-file " + planned.string() + " --json " + replayed.string());
  ASSERT_EQ(r.code, 0) << r.err;
  const json a = read_json(planned), b = read_json(replayed);
  ASSERT_EQ(a["views"].size(), b["views"].size());
  for (std::size_t i = 0; i < a["views"].size(); ++i) {
    EXPECT_EQ(a["views"][i]["rank_fraction"], b["views"][i]["rank_fraction"]);
    EXPECT_EQ(a["views"][i]["seen_fraction"], b["views"][i]["seen_fraction"]);
    EXPECT_DOUBLE_EQ(a["views"][i]["gain"].get<double>(), b["views"][i]["gain"].get<double>());
  }
}

TEST(GonioCli, PixelReachesRankFourInFourViewsAndReplays) {
  const auto planned = write_temp("pixel.json", "");
  const Result r = gonio("pixel --views 6 --json " + planned.string());
  ASSERT_EQ(r.code, 0) << r.err;
  const json j = read_json(planned);
  ASSERT_EQ(j["views"].size(), 6u);
  for (int v = 0; v < 6; ++v) {
    EXPECT_EQ(j["views"][v]["rank"].get<int>(), std::min(v + 1, 4));
    const auto sv = j["views"][v]["cov_singular_values"].get<std::vector<double>>();
    ASSERT_EQ(sv.size(), 4u);
    EXPECT_TRUE(std::is_sorted(sv.begin(), sv.end()));
    EXPECT_NEAR(j["views"][v]["norm2"].get<double>(), sv.back(), 1e-12 * sv.back());
  }
  const auto replayed = write_temp("replayed.json", "");
  ASSERT_EQ(gonio("pixel --replay " + planned.string() + " --json " + replayed.string()).code, 0);
  const json k = read_json(replayed);
  for (int v = 0; v < 6; ++v)
    for (int s = 0; s < 4; ++s)
      EXPECT_NEAR(k["views"][v]["cov_singular_values"][s].get<double>(),
                  j["views"][v]["cov_singular_values"][s].get<double>(),
                  1e-9 * j["views"][v]["cov_singular_values"][3].get<double>());
}

TEST(GonioCli, WritesTheUncertaintyImage) {
  const auto png = write_temp("u.png", "");
  ASSERT_EQ(gonio("plan --mesh sphere --atlas 40 --views 2 --uncertainty-png " + png.string()).code, 0);
  std::ifstream in(png, std::ios::binary);
  std::string head(24, '\0');
  in.read(head.data(), 24);
  EXPECT_EQ(head.substr(1, 3), "PNG");
  auto be32 = [&](int at) {
    return (std::uint8_t(head[at]) << 24) | (std::uint8_t(head[at + 1]) << 16) | (std::uint8_t(head[at + 2]) << 8) |
           std::uint8_t(head[at + 3]);
  };
  EXPECT_EQ(be32(16), 40u);
  EXPECT_EQ(be32(20), 40u);
}

TEST(GonioCli, PlansOnTheGpuWhenAsked) {
  const auto out = write_temp("gpu.json", "");
  const Result r = gonio("plan --mesh sphere --atlas 32 --views 2 --evaluator gpu --json " + out.string());
  if (r.code != 0 && r.err.find("no headless OpenGL") != std::string::npos) GTEST_SKIP() << r.err;
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Contains(r.out, "evaluator gpu ("));
  EXPECT_EQ(read_json(out)["evaluator"].get<std::string>().substr(0, 5), "gpu (");
  EXPECT_TRUE(Contains(gonio("plan --mesh sphere --atlas 32 --views 1 --evaluator cpu").out, "evaluator cpu\n"));
}

TEST(GonioCli, RendersPngAndExr) {
  const auto png = write_temp("r.png", "");
  const Result r = gonio(
      "render --mesh torus --camera 0.5,-2.8,1.5 --light -1.5,-0.5,2.2 --width 64 --height 48 --out " + png.string());
  if (r.code != 0 && r.err.find("no headless OpenGL") != std::string::npos) GTEST_SKIP() << r.err;
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Contains(r.out, "of 3072 pixels"));
  for (const char* suffix : {".png", ".object.png", ".shadow.png"}) {
    std::ifstream in(png.parent_path() / (std::string("r") + suffix), std::ios::binary);
    std::string head(26, '\0');
    in.read(head.data(), 26);
    EXPECT_EQ(head.substr(1, 3), "PNG") << suffix;
    EXPECT_EQ(std::uint8_t(head[19]), 64) << suffix;                                      // width, low byte
    EXPECT_EQ(std::uint8_t(head[23]), 48) << suffix;                                      // height, low byte
    EXPECT_EQ(std::uint8_t(head[24]), std::string(suffix) == ".png" ? 16 : 8) << suffix;  // bit depth
  }
  const auto exr = write_temp("r.exr", "");
  ASSERT_EQ(
      gonio("render --mesh sphere --camera 0,-3,0.5 --light 1,-2,2 --width 32 --height 32 --out " + exr.string()).code,
      0);
  std::ifstream in(exr, std::ios::binary);
  unsigned char magic[4] = {};
  in.read(reinterpret_cast<char*>(magic), 4);
  EXPECT_EQ(magic[0], 0x76);
  EXPECT_EQ(magic[1], 0x2f);
  EXPECT_EQ(magic[2], 0x31);
  EXPECT_EQ(magic[3], 0x01);
}

// Bad input: non-zero exit, one line on stderr naming the problem, nothing on stdout.
void expect_refused(const std::string& args, const std::string& says) {
  const Result r = gonio(args);
  EXPECT_NE(r.code, 0) << args;
  EXPECT_EQ(lines(r.err), 1) << args << "\n" << r.err;
  EXPECT_TRUE(Contains(r.err, says)) << args;
}

TEST(GonioCli, RefusesBadInputClearly) {
  const std::string empty = write_temp("empty.obj", "").string();
  const std::string broken = write_temp("broken.off", "OFF\n3 1 0\n0 0\n").string();
  const std::string bad_json = write_temp("views.json", "{\"views\": [{\"camera\": [1, 2]}]").string();
  const std::string short_view = write_temp("short.json", "{\"views\": [{\"camera\": [3, 0, 0]}]}").string();
  const std::string inside =
      write_temp("inside.json", "{\"views\": [{\"camera\": [0.5, 0, 0], \"light\": [0, 3, 0]}]}").string();
  expect_refused("plan --mesh /no/such/mesh.obj", "mesh '/no/such/mesh.obj': no such file");
  expect_refused("plan --mesh " + empty, "the file is empty");
  expect_refused("plan --mesh " + broken, "broken.off': the header declares 3 vertices and 1 face");
  expect_refused("plan --mesh sphere --views 0", "--views must be a positive number");
  expect_refused("plan --mesh sphere --views -3", "--views must be a positive number");
  expect_refused("plan --mesh sphere --beta 0.3,-0.8,zero,10", "'zero' is not a finite number");
  expect_refused("plan --mesh sphere --beta 0.3,-0.8,0.8", "4 parameters");
  expect_refused("plan --mesh sphere --norm 3", "--norm must be 2 or frob");
  expect_refused("plan --mesh sphere --distance 0.5", "--distance must be more than 1");
  expect_refused("plan --mesh sphere --strategy clever",
                 "--strategy must be planner, random, uniform, front or views, not 'clever'");
  expect_refused("plan --mesh sphere --atlas 2", "--atlas must lie in [8, 4096] texels per side");
  expect_refused("plan --mesh sphere --views ten", "--views");
  expect_refused("replay --mesh sphere --views-file " + bad_json, "not valid JSON");
  expect_refused("replay --mesh sphere --views-file " + short_view, "view 1 needs \"camera\" and \"light\"");
  expect_refused("replay --mesh sphere --views-file " + inside, "outside the bounding sphere");
  expect_refused("pixel --replay /no/such.json", "cannot open '/no/such.json'");
  expect_refused("plan --mesh sphere --evaluator tpu", "--evaluator must be cpu, gpu or auto, not 'tpu'");
  expect_refused("render --mesh sphere --camera 0,-3,0 --light 1,1,2 --out x.jpg",
                 "--out must name a .png or .exr file");
  expect_refused("render --mesh sphere --camera 0,-3 --light 1,1,2 --out x.png", "--camera takes x,y,z");
  expect_refused("render --mesh sphere --camera 0,-0.5,0 --light 1,1,2 --out x.png", "outside the bounding sphere");
}

// Numbers beyond a double: the file and the key, never the parser's bare message.
TEST(GonioCli, RefusesOutOfRangeNumbersNamingFileAndKey) {
  const std::string huge = write_temp("huge.json", R"({"views": [{"camera": [3, 0, 0], "light": [0, 3, 0]},
                                                        {"camera": [1e400, 0, 0], "light": [0, 3, 0]}]})")
                               .string();
  expect_refused("replay --mesh sphere --atlas 16 --views-file " + huge,
                 huge + ": view 2 camera: 1e400 is out of range");
  const std::string elsewhere =
      write_temp("elsewhere.json", R"({"note": {"scale": [1, -1e999]}, "views": []})").string();
  expect_refused("replay --mesh sphere --atlas 16 --views-file " + elsewhere,
                 elsewhere + ": at /note/scale/1: -1e999 is out of range");
  const std::string light =
      write_temp("light.json", R"({"views": [{"wi": [0, 0, 1], "wo": [0, 0, -1e309]}]})").string();
  expect_refused("pixel --replay " + light, light + ": view 1 wo: -1e309 is out of range");
  const std::string far =
      write_temp("far.json", R"({"views": [{"camera": [1e200, 0, 0], "light": [0, 3, 0]}]})").string();
  expect_refused("replay --mesh sphere --atlas 16 --views-file " + far, far + ": view 1: a position lies too far away");
}

// Directions of any magnitude are scaled safely: [1e200, 0, 1e200] is [1, 0, 1], never (0, 0, 0).
TEST(GonioCli, PixelNormalisesHugeAndTinyDirections) {
  const auto run_pixel = [](const std::string& wi) {
    const std::string views =
        write_temp("dirs.json", R"({"views": [{"wi": )" + wi + R"(, "wo": [0, 0, 1]}]})").string();
    const auto out = write_temp("dirs-out.json", "");
    const Result r = gonio("pixel --replay " + views + " --json " + out.string());
    EXPECT_EQ(r.code, 0) << wi << ": " << r.err;
    return r.code == 0 ? read_json(out)["views"][0] : json();
  };
  const json plain = run_pixel("[1, 0, 1]");
  ASSERT_EQ(plain["rank"].get<int>(), 1);
  for (const char* wi : {"[1e200, 0, 1e200]", "[1e-320, 0, 1e-320]", "[1.7e308, 0, 1.7e308]"}) {
    const json v = run_pixel(wi);
    ASSERT_FALSE(v.is_null()) << wi;
    EXPECT_EQ(v["rank"], plain["rank"]) << wi;
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(v["wi"][i].get<double>(), plain["wi"][i].get<double>(), 1e-15) << wi;
    EXPECT_NEAR(v["norm2"].get<double>(), plain["norm2"].get<double>(), 1e-12 * plain["norm2"].get<double>()) << wi;
  }
  const std::string zero = write_temp("zero.json", R"({"views": [{"wi": [0, 0, 0], "wo": [0, 0, 1]}]})").string();
  expect_refused("pixel --replay " + zero, zero + ": view 1 wi is zero: it has no direction");
}

// Numbers on the command line: decimal, finite, nothing around them; the refusal says which.
TEST(GonioCli, ParsesCommandLineNumbersStrictly) {
  const std::string cmd = "render --mesh sphere --light 1,1,2 --out x.png --camera ";
  expect_refused(cmd + "0x10,0,3", "--camera: '0x10' is not a finite number: hexadecimal is not accepted");
  expect_refused(cmd + "1e400,0,3", "--camera: '1e400' is not a finite number: it is out of range of a double");
  expect_refused(cmd + "-inf,0,3", "--camera: '-inf' is not a finite number: infinity and NaN are not accepted");
  expect_refused(cmd + ",0,3", "--camera: '' is not a finite number: it is empty");
  expect_refused(cmd + "+-3,0,3", "--camera: '+-3' is not a finite number: a sign must be followed by digits");
  expect_refused(cmd + "'3 ,0,3'", "--camera: '3 ' is not a finite number: it has spaces around it");
  expect_refused(cmd + "3m,0,3", "--camera: '3m' is not a finite number: 'm' follows the number 3");
}

// gonio bench: a grid it cannot run is refused naming the flag, the file or the key.
TEST(GonioCli, BenchRefusesAGridItCannotRun) {
  const std::string out = " --out " + (std::filesystem::temp_directory_path() / "bench-refused").string();
  expect_refused("bench --material clay --strategy best" + out,
                 "--strategy must be planner, random, uniform, front or views, not 'best'");
  expect_refused("bench --material clay --strategy views" + out, "--strategy: 'views' replays a list");
  expect_refused("bench --material clay --views 0" + out, "--views: 0 is out of range [1, 200]");
  expect_refused("bench --material clay --views 12,12" + out, "--views: a view count is named twice");
  expect_refused("bench --material clay --seeds -1" + out, "--seeds: -1.000000 is not a whole number in [0, 1e9]");
  expect_refused("bench --material clay --views 12.5" + out, "--views: 12.500000 is not a whole number in [0, 1e9]");
  expect_refused("bench --material velvet" + out, "material: 'velvet' is not clay, paint, metal");
  expect_refused("bench --material 0.3,-1,1" + out, "material '0.3,-1,1': a material takes rho_d, c_xy, c_z, N");
  const std::string bad = write_temp("bad-material.toml", "model = \"ggx\"\nroughness = 0.2\nshine = 1\n").string();
  expect_refused("bench --material " + bad + out, bad + ":3: material.shine: unknown key");
  const std::string merl = write_temp("short.toml", "model = \"merl\"\nfile = \"short.binary\"\n").string();
  write_temp("short.binary", "not a table");
  expect_refused("bench --material " + merl + out, "material.file: MERL file '");
}

// A grid of two materials (one off the fit's prior shape) and two strategies, end to end: every
// cell in bench.json, the table on stdout, the plot, and the same figures for the same seeds.
TEST(GonioCli, BenchMeasuresHeldOutErrorAgainstTheFloor) {
  const auto dir = std::filesystem::temp_directory_path() / ("bench-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  const std::string grid =
      "bench --material clay --material 0.3,-1.08,0.9,10 --strategy planner,uniform --views 12 --held-out 6 --atlas 64 "
      "--jobs 2 --out ";
  const Result r = gonio(grid + (dir / "a").string());
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(Contains(r.out, "material ")) << r.out;
  EXPECT_EQ(lines(r.out), 1 + 4 + 1) << r.out;  // the header, a row per material and strategy, where it wrote
  EXPECT_TRUE(Contains(r.err, "4/4 cells")) << r.err;
  const json a = read_json(dir / "a" / "bench.json");
  ASSERT_EQ(a.at("cells").size(), 4u);
  EXPECT_EQ(a.at("held_out").size(), 6u);
  for (const auto& c : a.at("cells")) {
    EXPECT_FALSE(c.contains("failure")) << c;
    EXPECT_EQ(c.at("clusters"), 1) << c;  // each material is homogeneous
    EXPECT_GT(c.at("pixels").get<double>(), 10000) << c;
    EXPECT_LT(c.at("error_fitted").get<double>(), 0.02) << c;
    EXPECT_LT(c.at("floor_fitted").get<double>(), 0.005) << c;  // both are the fit's own model
    EXPECT_LT(c.at("rho").at("median").get<double>(), 0.02) << c;
    for (const auto& m : c.at("mirror")) EXPECT_LT(std::abs(m.at("error").get<double>()), 0.05) << c;
  }
  std::ifstream png(dir / "a" / "bench.png", std::ios::binary);
  char head[8] = {};
  png.read(head, 8);
  EXPECT_EQ(std::string(head + 1, 3), "PNG");
  // The same seeds, the same figures (but the seconds).
  ASSERT_EQ(gonio(grid + (dir / "b").string()).code, 0);
  const json b = read_json(dir / "b" / "bench.json");
  EXPECT_EQ(a.at("held_out"), b.at("held_out"));
  for (std::size_t k = 0; k < 4; ++k)
    for (const char* key : {"error_all", "error_fitted", "floor_all", "floor_fitted", "fitted_share", "mirror"})
      EXPECT_EQ(a.at("cells")[k].at(key), b.at("cells")[k].at(key)) << key << " of cell " << k;
  std::filesystem::remove_all(dir);
}

// --colour: an RGB camera, so a coloured truth is fitted per channel: its diffuse colour comes
// back channel by channel (in mono the fit holds only the channels' mean).
TEST(GonioCli, BenchInColourFitsEachChannel) {
  const auto dir = std::filesystem::temp_directory_path() / ("bench-colour-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const auto material = dir / "orange.toml";
  std::ofstream(material) << "model = \"lafortune\"\ndiffuse = [0.45, 0.2, 0.05]\n"
                             "lobes = [{ cx = -1.1, cy = -1.1, cz = 0.9, n = 12 }]\n";
  const std::string grid = "bench --colour --material " + material.string() +
                           " --views 12 --held-out 6 --atlas 64 --jobs 2 --out " + (dir / "out").string();
  const Result r = gonio(grid);
  ASSERT_EQ(r.code, 0) << r.err;
  const json a = read_json(dir / "out" / "bench.json");
  EXPECT_EQ(a.at("colour"), true);
  ASSERT_EQ(a.at("cells").size(), 1u);
  const json& c = a.at("cells")[0];
  EXPECT_FALSE(c.contains("failure")) << c;
  EXPECT_EQ(c.at("channels"), 3) << c;
  EXPECT_EQ(c.at("clusters"), 1) << c;
  EXPECT_LT(c.at("rho").at("median").get<double>(), 0.02) << c;  // the worst channel of each texel
  EXPECT_LT(c.at("error_fitted").get<double>(), 0.02) << c;
  std::filesystem::remove_all(dir);
}

}  // namespace
