#include "gonio/device/rig_config.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <numbers>
#include <set>
#include <sstream>
#include <vector>

#include "gonio/base/config_table.h"
#include "gonio/base/names.h"

namespace gonio::drivers {

namespace {

using base::config::describe;
using base::config::Table;

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kQuarterTurn = std::numbers::pi / 2 + 1e-12;  // 90°, and what rounding adds to it

RegisterProfile read_profile(Table& t) {
  RegisterProfile p = RegisterProfile::gonio();
  p.target_position = t.integer("target_position", p.target_position, 0, 65535);
  p.actual_position = t.integer("actual_position", p.actual_position, 0, 65535);
  p.velocity = t.integer("velocity", p.velocity, 0, 65535);
  p.acceleration = t.integer("acceleration", p.acceleration, 0, 65535);
  p.control = t.integer("control", p.control, 0, 65535);
  p.status = t.integer("status", p.status, 0, 65535);
  p.fault_code = t.integer("fault_code", p.fault_code, 0, 65535);
  p.width = t.integer("width", p.width, 16, 32);
  p.high_word_first = t.flag("high_word_first", p.high_word_first);
  p.velocity_width = t.integer("velocity_width", p.width, 16, 32);
  p.acceleration_width = t.integer("acceleration_width", p.width, 16, 32);
  p.velocity_unit = t.number("velocity_unit", p.velocity_unit, 1e-9, 1e9);
  p.acceleration_unit = t.number("acceleration_unit", p.acceleration_unit, 1e-9, 1e12);
  p.position_band = t.integer("position_band", p.position_band, 0, 65535);
  // A bit by number; optional ones may be "none".
  auto bit = [&](const char* key, std::uint16_t fallback, bool optional = false) {
    if (const toml::node* n = t.find(key); optional && n && n->is_string()) {
      if (*n->value<std::string>() != "none") t.fail(n, key, "must be a bit number 0-15 or \"none\"");
      return std::uint16_t{0};
    }
    int b = 0;
    while (b < 15 && (1u << b) != fallback) ++b;
    return static_cast<std::uint16_t>(1u << t.integer(key, b, 0, 15));
  };
  p.enable = bit("enable_bit", p.enable);
  p.start = bit("start_bit", p.start, true);
  p.home = bit("home_bit", p.home);
  p.stop = bit("stop_bit", p.stop, true);
  p.quick_stop = bit("quick_stop_bit", p.quick_stop);
  p.fault_reset = bit("fault_reset_bit", p.fault_reset);
  p.enabled = bit("enabled_bit", p.enabled);
  p.homed = bit("homed_bit", p.homed);
  p.moving = bit("moving_bit", p.moving, true);
  p.in_position = bit("in_position_bit", p.in_position);
  p.fault = bit("fault_bit", p.fault);
  p.limit_low = bit("limit_low_bit", p.limit_low, true);
  p.limit_high = bit("limit_high_bit", p.limit_high, true);
  p.quick_stopped = bit("quick_stopped_bit", p.quick_stopped, true);
  return p;
}

// The profile's quantities as register ranges; none may overlap another or run past register
// 65535. Blames the key of the range set in the file (the later of two where both are).
void check_layout(Table& t, const toml::table& table, const RegisterProfile& p) {
  struct Range {
    const char* key;
    int first, words;
  };
  std::vector<Range> ranges = {{"target_position", p.target_position, p.words()},
                               {"actual_position", p.actual_position, p.words()},
                               {"velocity", p.velocity, RegisterProfile::words(p.velocity_width)},
                               {"acceleration", p.acceleration, RegisterProfile::words(p.acceleration_width)},
                               {"control", p.control, 1},
                               {"status", p.status, 1},
                               {"fault_code", p.fault_code, 1}};
  if (p.position_band >= 0) ranges.push_back({"position_band", p.position_band, p.words()});
  auto span = [](const Range& r) {
    return r.words == 1 ? "register " + std::to_string(r.first)
                        : "registers " + std::to_string(r.first) + "-" + std::to_string(r.first + r.words - 1);
  };
  for (const Range& r : ranges)
    if (r.first + r.words - 1 > 65535)
      t.fail(table.get(r.key), r.key,
             "register " + std::to_string(r.first) + " holds a " + std::to_string(16 * r.words) + "-bit value in " +
                 span(r) + ", past the last register (65535)");
  for (std::size_t i = 0; i < ranges.size(); ++i)
    for (std::size_t j = i + 1; j < ranges.size(); ++j) {
      const Range &a = ranges[i], &b = ranges[j];
      if (a.first < b.first + b.words && b.first < a.first + a.words) {
        const bool b_set = table.get(b.key) != nullptr;
        const Range& blamed = b_set || !table.get(a.key) ? b : a;
        const Range& other = &blamed == &b ? a : b;
        t.fail(table.get(blamed.key), blamed.key,
               span(blamed) + (blamed.words == 1 ? " overlaps " : " overlap ") + other.key + " (" + span(other) + ")");
      }
    }
}

// The largest magnitude a signed register of `bits` holds, each way.
std::int64_t register_max(int bits) {
  return bits == 16 ? 32767 : 2147483647;
}
std::int64_t register_min(int bits) {
  return bits == 16 ? -32768 : -2147483648LL;
}

// [profiles.NAME]: register layouts beside gonio's own.
std::map<std::string, RegisterProfile> read_profiles(Table& top, const std::string& file) {
  std::map<std::string, RegisterProfile> profiles{{"gonio", RegisterProfile::gonio()}};
  const auto* n = top.find("profiles");
  if (!n) return profiles;
  if (!n->is_table()) top.fail(n, "profiles", "must be a table of register profiles");
  Table pt(*n->as_table(), "profiles", file);
  for (const auto& [k, v] : *n->as_table()) {
    const std::string name(k.str());
    pt.find(name);
    if (!v.is_table()) pt.fail(&v, name, "must be a table");
    Table t(*v.as_table(), "profiles." + name, file);
    RegisterProfile p = read_profile(t);
    p.name = name;
    t.no_unknown_keys();
    if (auto why = p.validate(); !why.empty()) t.fail(&v, "", why);
    check_layout(t, *v.as_table(), p);
    profiles[name] = p;
  }
  return profiles;
}

Connection read_connection(Table t) {
  Connection c;
  c.host = t.text("host", c.host);
  c.port = t.integer("port", c.port, 1, 65535);
  c.device = t.text("device", "");
  c.baud = t.integer("baud", c.baud, 1200, 4000000);
  c.timeout = t.number("timeout_ms", 200, 1, 60000) / 1000.0;
  c.reconnect_backoff = t.number("reconnect_backoff_ms", 50, 1, 60000) / 1000.0;
  c.reconnect_attempts = t.integer("reconnect_attempts", 5, 0, 100);
  t.no_unknown_keys();
  return c;
}

// [geometry]: the arms' lengths, pivots and offsets, and the least camera-light separation.
void read_geometry(Table t, RigConfig& c) {
  c.camera_radius = t.number("camera_radius_mm", 600, 1, 1e5, true) / 1000.0;
  c.light_radius = t.number("light_radius_mm", 600, 1, 1e5, true) / 1000.0;
  c.camera_pivot_height = t.number("camera_pivot_height_mm", 0, -1e5, 1e5) / 1000.0;
  c.light_pivot_height = t.number("light_pivot_height_mm", 0, -1e5, 1e5) / 1000.0;
  c.camera_side_offset = t.number("camera_side_offset_mm", 0, -1e5, 1e5) / 1000.0;
  c.light_side_offset = t.number("light_side_offset_mm", 0, -1e5, 1e5) / 1000.0;
  c.min_separation = t.number("min_separation_deg", 5, 0, 179) * kDeg;
  if (!(c.min_separation > 0))
    t.fail(t.find("min_separation_deg"), "min_separation_deg",
           "must be above 0: the light arm would be let into the camera");
  // An arm's pivot above or below the object's centre by more than its radius never points at it.
  if (std::abs(c.camera_pivot_height) >= c.camera_radius)
    t.fail(t.find("camera_pivot_height_mm"), "camera_pivot_height_mm",
           "must be within the camera arm's reach (camera_radius_mm)");
  if (std::abs(c.light_pivot_height) >= c.light_radius)
    t.fail(t.find("light_pivot_height_mm"), "light_pivot_height_mm",
           "must be within the light arm's reach (light_radius_mm)");
  t.no_unknown_keys();
}

// Every value gonio writes must fit its register (RegisterProfile::encode refuses one that does
// not, signed): the soft limits and home as targets, the tolerance as the position band, the
// maxima as velocity and acceleration steps. Otherwise every move would fault.
void check_registers(Table& t, const AxisConfig& a, const std::string& profile) {
  auto fits = [&](const char* key, double value, int bits, const std::string& what) {
    const std::int64_t n = std::llround(value);
    if (n >= register_min(bits) && n <= register_max(bits)) return;
    std::ostringstream s;
    s.precision(10);
    s << "is " << n << " " << what << " at " << a.counts_per_radian * kDeg << " counts/deg, beyond the " << bits
      << "-bit register of profile '" << profile << "' (" << register_min(bits) << " to " << register_max(bits) << ")";
    t.fail(t.find(key), key, s.str());
  };
  const int pw = a.profile.width;
  fits("soft_min_deg", a.soft_min * a.counts_per_radian, pw, "counts");
  fits("soft_max_deg", a.soft_max * a.counts_per_radian, pw, "counts");
  fits("home_deg", a.home_position * a.counts_per_radian, pw, "counts");
  if (a.profile.position_band >= 0) fits("tolerance_deg", a.tolerance * a.counts_per_radian, pw, "counts");
  fits("max_velocity_deg_s", std::floor(a.max_velocity * a.counts_per_radian / a.profile.velocity_unit),
       a.profile.velocity_width, "velocity steps");
  fits("max_acceleration_deg_s2", std::floor(a.max_acceleration * a.counts_per_radian / a.profile.acceleration_unit),
       a.profile.acceleration_width, "acceleration steps");
  // Commands are rounded down to whole register steps, never above the maxima; a maximum below
  // one step could not be commanded at all.
  const double v_step = a.profile.velocity_unit / a.counts_per_radian,
               a_step = a.profile.acceleration_unit / a.counts_per_radian;
  if (a.max_velocity < v_step)
    t.fail(t.find("max_velocity_deg_s"), "max_velocity_deg_s",
           "is below one velocity step of profile '" + profile + "' (" + std::to_string(v_step / kDeg) + " deg/s)");
  if (a.max_acceleration < a_step)
    t.fail(
        t.find("max_acceleration_deg_s2"), "max_acceleration_deg_s2",
        "is below one acceleration step of profile '" + profile + "' (" + std::to_string(a_step / kDeg) + " deg/s^2)");
}

// One [[axis]].
AxisConfig read_axis(Table& t, const std::map<std::string, RegisterProfile>& profiles) {
  AxisConfig a;
  a.name = t.text("name", "", true);
  if (a.name.empty() ||
      std::any_of(a.name.begin(), a.name.end(), [](unsigned char ch) { return ch < 0x20 || ch == 0x7f; }))
    t.fail(t.find("name"), "name", "must be a name (not empty, no control characters)");
  if (!t.has("role")) t.fail(nullptr, "role", "missing");
  a.role = t.choice("role", AxisRole::turntable);
  a.unit = t.integer("unit", 1, 1, 247);
  a.counts_per_radian = t.number("counts_per_degree", 0, 1e-3, 1e9, true) / kDeg;
  a.soft_min = t.number("soft_min_deg", 0, -3600, 3600, true) * kDeg;
  a.soft_max = t.number("soft_max_deg", 0, -3600, 3600, true) * kDeg;
  if (!(a.soft_min < a.soft_max)) t.fail(t.find("soft_max_deg"), "soft_max_deg", "must be above soft_min_deg");
  // An elevation is measured from the horizon: past ±90° the arm would be over the zenith,
  // which the kinematics cannot mean.
  if (a.role == AxisRole::camera_elevation || a.role == AxisRole::light_elevation) {
    if (a.soft_min < -kQuarterTurn)
      t.fail(t.find("soft_min_deg"), "soft_min_deg", "an elevation arm's limit must lie within ±90°");
    if (a.soft_max > kQuarterTurn)
      t.fail(t.find("soft_max_deg"), "soft_max_deg", "an elevation arm's limit must lie within ±90°");
  }
  a.max_velocity = t.number("max_velocity_deg_s", 0, 1e-3, 1e5, true) * kDeg;
  a.max_acceleration = t.number("max_acceleration_deg_s2", 0, 1e-3, 1e6, true) * kDeg;
  a.tolerance = t.number("tolerance_deg", 0.01, 1e-6, 10) * kDeg;
  a.home_position = t.number("home_deg", 0, -3600, 3600) * kDeg;
  if (a.home_position < a.soft_min || a.home_position > a.soft_max)
    t.fail(t.find("home_deg"), "home_deg", "lies outside the soft limits");
  const std::string profile = t.text("profile", "gonio");
  auto it = profiles.find(profile);
  if (it == profiles.end()) t.fail(t.find("profile"), "profile", "no profile '" + profile + "' under [profiles]");
  a.profile = it->second;
  check_registers(t, a, profile);
  t.no_unknown_keys();
  return a;
}

// The [[axis]] tables: one each of the four roles, names and units used once.
std::vector<AxisConfig> read_axes(Table& top, const std::string& file,
                                  const std::map<std::string, RegisterProfile>& profiles) {
  const toml::node* axes = top.find("axis");
  if (!axes || !axes->is_array_of_tables()) top.fail(axes, "axis", "needs one [[axis]] table per axis");
  std::vector<AxisConfig> out;
  std::set<std::string> names;
  std::set<int> units;
  for (const auto& node : *axes->as_array()) {
    Table t(*node.as_table(), "axis[" + std::to_string(out.size()) + "]", file);
    AxisConfig a = read_axis(t, profiles);
    if (!names.insert(a.name).second) t.fail(t.find("name"), "name", "'" + a.name + "' is used twice");
    if (!units.insert(a.unit).second)
      t.fail(t.find("unit"), "unit", "unit " + std::to_string(a.unit) + " is used twice");
    out.push_back(std::move(a));
  }
  for (AxisRole r :
       {AxisRole::turntable, AxisRole::camera_elevation, AxisRole::light_azimuth, AxisRole::light_elevation}) {
    const auto n = std::count_if(out.begin(), out.end(), [r](const AxisConfig& a) { return a.role == r; });
    if (n != 1)
      top.fail(axes, "axis", std::string("needs exactly one ") + to_string(r) + " axis, has " + std::to_string(n));
  }
  return out;
}

// [camera]; `files`: whether the files it names must be there.
CameraConfig read_camera(Table t, const std::string& file, RigConfig::Files files) {
  CameraConfig camera;
  camera.driver = t.text("driver", "virtual");
  if (camera.driver != "virtual" && camera.driver != "aravis" && camera.driver != "v4l2")
    t.fail(t.find("driver"), "driver", "'" + camera.driver + "' is not virtual, aravis or v4l2");
  camera.id = t.text("id", "");
  if (camera.driver != "virtual" && camera.id.empty()) t.fail(nullptr, "id", "missing: which camera to open");
  camera.exposure = t.number("exposure_ms", 10, 1e-3, 6e5) / 1000.0;
  camera.gain = t.number("gain", 0, -100, 100);
  const std::string format = t.text("format", "Mono16");
  const auto pf = pixel_format_named(format);
  if (!pf)
    t.fail(t.find("format"), "format",
           "'" + format +
               "' is not Mono8, Mono16, BayerRG8, BayerGR8, BayerGB8, BayerBG8 (or their 16-bit forms), RGB8 or RGB16");
  camera.format = *pf;
  camera.width = t.integer("width", 640, 1, 16384);
  camera.height = t.integer("height", 480, 1, 16384);
  // A file the rig refers to, from the rig file's folder; refused where it is not there.
  auto referenced = [&](const std::string& key) -> std::string {
    const std::string r = t.text(key, "");
    if (r.empty()) return {};
    const std::filesystem::path p(r);
    const std::filesystem::path found = p.is_absolute() ? p : std::filesystem::path(file).parent_path() / p;
    std::error_code ec;
    if (files == RigConfig::Files::must_exist && !std::filesystem::is_regular_file(found, ec))
      t.fail(t.find(key), key, "'" + found.string() + "' is not a file");
    return found.string();
  };
  camera.response = referenced("response");
  // Not checked: `gonio rig calibrate` may be about to write it; read, and refused, where used.
  if (const std::string r = t.text("calibration", ""); !r.empty()) {
    const std::filesystem::path p(r);
    camera.calibration = (p.is_absolute() ? p : std::filesystem::path(file).parent_path() / p).string();
  }
  t.no_unknown_keys();
  return camera;
}

// [light]; a lamp on the bus must not take an axis's unit.
LightConfig read_light(Table t, const std::vector<AxisConfig>& axes) {
  LightConfig light;
  light.driver = t.text("driver", "virtual");
  if (light.driver != "virtual" && light.driver != "fixed" && light.driver != "usb" && light.driver != "modbus")
    t.fail(t.find("driver"), "driver", "'" + light.driver + "' is not virtual, fixed, usb or modbus");
  light.vendor = static_cast<std::uint16_t>(t.integer("vendor", 0, 0, 65535));
  light.product = static_cast<std::uint16_t>(t.integer("product", 0, 0, 65535));
  light.interface = t.integer("interface", 0, 0, 255);
  light.endpoint = t.integer("endpoint", 1, 0, 255);
  light.on_command = t.bytes("on_command");
  light.off_command = t.bytes("off_command");
  light.intensity_prefix = t.bytes("intensity_prefix");
  if (light.driver == "usb" && (light.on_command.empty() || light.off_command.empty()))
    t.fail(nullptr, "on_command", "a USB light needs on_command and off_command");
  light.unit = t.integer("unit", 0, 1, 247);
  light.switch_register = t.integer("switch_register", 0, 0, 65535);
  light.intensity_register = t.integer("intensity_register", 1, 0, 65535);
  light.intensity_full_scale = t.integer("intensity_full_scale", 1000, 1, 65535);
  light.intensity_w_sr = t.number("intensity_w_sr", 0, 0, 1e6);
  if (light.driver == "modbus") {
    if (!light.unit) t.fail(nullptr, "unit", "missing: the Modbus unit id of the lamp's relay or dimmer");
    for (const auto& a : axes)
      if (a.unit == light.unit)
        t.fail(t.find("unit"), "unit", "unit " + std::to_string(light.unit) + " is axis '" + a.name + "'s");
    if (light.switch_register == light.intensity_register)
      t.fail(t.find("intensity_register"), "intensity_register", "is the switch register");
  }
  t.no_unknown_keys();
  return light;
}

}  // namespace

const char* to_string(AxisRole role) {
  return base::enum_name(role).data();
}  // each name a literal

const AxisConfig& RigConfig::axis(AxisRole role) const {
  for (const auto& a : axes)
    if (a.role == role) return a;
  throw base::ConfigError(std::string("the rig has no ") + to_string(role) + " axis");
}

RigConfig RigConfig::load(const std::filesystem::path& path, Files files) {
  return parse(base::config::read_file(path, "rig configuration"), path.string(), files);
}

RigConfig RigConfig::parse(const std::string& text, const std::string& file, Files files) {
  const toml::table root = base::config::parse(text, file);
  Table top(root, "", file);
  RigConfig c;
  c.name = top.text("name", "rig");
  top.find("sim");  // the simulator's
  const auto profiles = read_profiles(top, file);
  c.connection = read_connection(top.subtable("connection"));
  if (!top.has("geometry")) top.fail(nullptr, "geometry", "missing");
  read_geometry(top.subtable("geometry"), c);
  c.axes = read_axes(top, file, profiles);
  c.camera = read_camera(top.subtable("camera"), file, files);
  c.light = read_light(top.subtable("light"), c.axes);
  top.no_unknown_keys();
  return c;
}

}  // namespace gonio::drivers
