#include "gonio/base/input.h"

#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <iterator>
#include <stdexcept>

namespace gonio::base {

using nlohmann::json;

double parse_number(const std::string& text, const std::string& what) {
  auto refuse = [&](const std::string& why) {
    return std::invalid_argument(what + ": '" + text + "' is not a finite number: " + why);
  };
  if (text.empty()) throw refuse("it is empty");
  if (std::isspace(static_cast<unsigned char>(text.front())) || std::isspace(static_cast<unsigned char>(text.back())))
    throw refuse("it has spaces around it");
  const char* first = text.data();
  const char* const last = text.data() + text.size();
  if (*first == '+') {  // from_chars takes '-' only
    ++first;
    if (first == last || *first == '+' || *first == '-') throw refuse("a sign must be followed by digits");
  }
  double v = 0.0;
  const auto [ptr, ec] = std::from_chars(first, last, v);
  if (ec == std::errc::result_out_of_range) throw refuse("it is out of range of a double");
  if (ec != std::errc()) throw refuse("it is not a decimal number");
  if (!std::isfinite(v)) throw refuse("infinity and NaN are not accepted");
  if (ptr != last) {
    const std::string rest(ptr, last);
    if ((rest[0] == 'x' || rest[0] == 'X') && std::string(first, ptr) == "0")
      throw refuse("hexadecimal is not accepted");
    throw refuse("'" + rest + "' follows the number " + std::string(text.data(), ptr));
  }
  return v;
}

std::vector<double> parse_numbers(const std::string& text, const std::string& what) {
  std::vector<double> out;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t end = std::min(text.find(',', start), text.size());
    out.push_back(parse_number(text.substr(start, end - start), what));
    start = end + 1;
  }
  return out;
}

Eigen::Vector3d unit_direction(const Eigen::Vector3d& v, const std::string& what) {
  const double largest = v.cwiseAbs().maxCoeff();
  if (!std::isfinite(largest)) throw std::invalid_argument(what + " is not finite");
  if (!(largest > 0.0)) throw std::invalid_argument(what + " is zero: it has no direction");
  return (v / largest).normalized();  // |v / largest| lies in [1, sqrt(3)]: no overflow, no underflow
}

Eigen::Vector3d read_vec(const json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 3) throw std::invalid_argument(where + " must be an array of 3 numbers");
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) {
    if (!j[i].is_number()) throw std::invalid_argument(where + " must be an array of 3 numbers");
    v[i] = j[i].get<double>();
    if (!std::isfinite(v[i])) throw std::invalid_argument(where + " has a non-finite number");
  }
  return v;
}

namespace {

// Follows a SAX parse to say where it stopped: the path of the value it was reading.
class PathTracker : public nlohmann::json_sax<json> {
 public:
  JsonPath path() const {
    JsonPath p;
    for (const auto& f : frames_) p.push_back(f.array ? std::to_string(f.next) : f.key);
    return p;
  }
  bool null() override { return value(); }
  bool boolean(bool) override { return value(); }
  bool number_integer(number_integer_t) override { return value(); }
  bool number_unsigned(number_unsigned_t) override { return value(); }
  bool number_float(number_float_t, const string_t&) override { return value(); }
  bool string(string_t&) override { return value(); }
  bool binary(binary_t&) override { return value(); }
  bool start_object(std::size_t) override { return open(false); }
  bool key(string_t& k) override {
    frames_.back().key = k;
    return true;
  }
  bool end_object() override { return close(); }
  bool start_array(std::size_t) override { return open(true); }
  bool end_array() override { return close(); }
  bool parse_error(std::size_t, const std::string&, const nlohmann::json::exception&) override { return false; }

 private:
  struct Frame {
    bool array = false;
    std::size_t next = 0;  // an array's element being read
    std::string key;       // an object's member being read
  };
  bool open(bool array) {
    frames_.push_back({array, 0, {}});
    return true;
  }
  bool close() {
    frames_.pop_back();
    return value();
  }
  bool value() {
    if (!frames_.empty() && frames_.back().array) ++frames_.back().next;
    return true;
  }
  std::vector<Frame> frames_;
};

}  // namespace

namespace {
std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::invalid_argument("cannot open '" + path + "'");
  return std::string((std::istreambuf_iterator<char>(in)), {});
}
}  // namespace

json read_json_file(const std::string& path, const std::function<std::string(const JsonPath&)>& describe) {
  return parse_json(read_text(path), path, describe);
}

json parse_json(const std::string& text, const std::string& path,
                const std::function<std::string(const JsonPath&)>& describe) {
  try {
    return json::parse(text);
  } catch (const json::out_of_range& e) {
    // nlohmann's only out_of_range while parsing: "number overflow parsing '1e400'" (406).
    std::string number = e.what();
    const auto quote = number.find('\'');
    number = quote == std::string::npos ? number : number.substr(quote + 1, number.size() - quote - 2);
    PathTracker tracker;
    json::sax_parse(text, &tracker);
    throw std::invalid_argument(path + ": " + describe(tracker.path()) + ": " + number +
                                " is out of range (a number's magnitude must stay below 1.8e308)");
  } catch (const json::parse_error& e) {
    throw std::invalid_argument("'" + path + "' is not valid JSON: " + e.what());
  }
}

json read_views_file(const std::string& path, std::initializer_list<const char*> keys) {
  return parse_views(read_text(path), path, keys);
}

json parse_views(const std::string& text, const std::string& path, std::initializer_list<const char*> keys) {
  json input = parse_json(text, path, [](const JsonPath& at) {
    // "view 2 camera" for views[1].camera[0]; elsewhere a JSON pointer.
    if (at.size() >= 3 && at[0] == "views" && !at[1].empty() && std::isdigit(static_cast<unsigned char>(at[1][0])))
      return "view " + std::to_string(std::stoull(at[1]) + 1) + " " + at[2];
    std::string pointer;
    for (const auto& k : at) pointer += "/" + k;
    return "at " + (pointer.empty() ? std::string("/") : pointer);
  });
  if (!input.is_object() || !input.contains("views") || !input["views"].is_array())
    throw std::invalid_argument("'" + path + "' must hold {\"views\": [...]}");
  json& views = input["views"];
  if (views.empty()) throw std::invalid_argument("'" + path + "' holds no views");
  for (std::size_t i = 0; i < views.size(); ++i) {
    bool complete = views[i].is_object();
    for (const char* k : keys) complete = complete && views[i].contains(k);
    if (!complete) {
      std::string need;
      for (const char* k : keys) need += std::string(need.empty() ? "" : " and ") + "\"" + k + "\"";
      throw std::invalid_argument(path + ": view " + std::to_string(i + 1) + " needs " + need);
    }
  }
  return std::move(views);
}

void write_json_file(const std::string& path, const json& j) {
  std::ofstream out(path);
  out << j.dump(2) << "\n";
  if (!out) throw std::runtime_error("cannot write '" + path + "'");
}

}  // namespace gonio::base
