#include "gonio/api/ctl.h"

#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

namespace gonio::api {

using nlohmann::json;

int exit_code(int s) {
  if (s >= 200 && s < 300) return kOk;
  if (s == 401) return kUnauthorized;
  if (s == 404) return kNotFound;
  if (s >= 500) return kServerError;
  return kRefused;
}

std::string progress_line(const json& v) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(0) << v.value("scan", "") << "  view " << v.value("index", 0) + 1 << "/"
    << v.value("total", 0) << "  ETA " << v.value("eta_s", 0.0) << " s  rank 0-4:";
  s << std::setprecision(1);
  if (v.contains("metrics") && v["metrics"].contains("rank_fraction"))
    for (const auto& f : v["metrics"]["rank_fraction"]) s << " " << 100.0 * f.get<double>();
  s << " %";
  if (v.contains("metrics")) s << "  seen " << 100.0 * v["metrics"].value("seen_fraction", 0.0) << " %";
  return s.str();
}

namespace {

// A reply's JSON in a few lines for people.
void describe(std::ostream& out, const json& j) {
  if (j.contains("scans")) {
    for (const auto& s : j["scans"])
      out << std::left << std::setw(11) << s.value("id", "") << std::setw(10) << s.value("state", "") << " "
          << s.value("views_done", 0) << "/" << s.value("views_total", 0) << "  " << s.value("name", "")
          << (s.value("message", "").empty() ? "" : "  (" + s.value("message", "") + ")") << "\n";
  } else if (j.contains("daemon")) {
    out << "goniod " << j["daemon"].value("api", "") << ", up " << std::fixed << std::setprecision(0)
        << j["daemon"].value("uptime_s", 0.0) << " s\n";
    if (j["active"].is_object())
      out << "running: " << j["active"].value("id", "") << " " << j["active"].value("views_done", 0) << "/"
          << j["active"].value("views_total", 0) << "\n";
    if (!j["queued"].empty()) out << "queued: " << j["queued"].dump() << "\n";
    if (j["rig"].value("available", false)) {
      for (const auto& a : j["rig"]["axes"]) out << "  " << a.get<std::string>() << "\n";
    } else {
      out << "rig: " << j["rig"].value("message", "") << "\n";
    }
  } else if (j.contains("views") && j.contains("scan")) {
    for (const auto& v : j["views"]) {
      const json& r = v["record"];
      out << std::setw(4) << v.value("index", 0) << "  camera " << r.value("camera", json::array()).dump() << "  light "
          << r.value("light", json::array()).dump() << "\n";
    }
  } else if (j.contains("entries") && j.contains("next")) {  // the audit trail
    for (const auto& e : j["entries"]) {
      const std::time_t t = static_cast<std::time_t>(e.value("time", 0.0));
      std::tm tm{};
      gmtime_r(&t, &tm);
      const std::string who = e.value("who", "");
      out << std::setw(6) << e.value("id", 0) << "  " << std::put_time(&tm, "%Y-%m-%dT%H:%M:%SZ") << "  "
          << (who.empty() ? "(no token)" : who)
          << (e["role"].is_string() ? " (" + e["role"].get<std::string>() + ")" : "")
          << (e.value("address", "").empty() ? "" : " from " + e.value("address", "")) << "  " << e.value("method", "")
          << " " << e.value("route", "") << " " << e["params"].dump() << "  -> "
          << (e["status"].is_number() ? std::to_string(e["status"].get<int>()) + " " : "")
          << (e["outcome"].is_string() ? e["outcome"].get<std::string>() : "(no outcome yet)") << "\n";
    }
    if (j["next"].is_string()) out << "more: gonioctl audit --before " << j["entries"].back().value("id", 0) << "\n";
  } else if (j.contains("ok") && j.contains("problems")) {
    out << (j["ok"].get<bool>() ? "valid" : "not valid") << ", predicted " << std::fixed << std::setprecision(0)
        << j.value("predicted_s", 0.0) << " s\n";
  } else if (j.contains("id") && j.contains("state")) {
    out << j.value("id", "") << " " << j.value("state", "") << " " << j.value("views_done", 0) << "/"
        << j.value("views_total", 0) << (j.value("message", "").empty() ? "" : "  (" + j.value("message", "") + ")")
        << "\n";
  } else {
    out << j.dump() << "\n";
  }
}

bool ended(const std::string& state) {
  return state == "completed" || state == "aborted" || state == "failed" || state == "paused";
}

}  // namespace

int Ctl::print(const Reply& r) {
  const json j = r.json();
  if (r.status >= 400) {
    if (json_) out_ << r.body << "\n";
    err_ << "gonioctl: " << r.error() << "\n";
    if (j.is_object() && j.contains("problems"))
      for (const auto& p : j["problems"]) err_ << "  " << p.get<std::string>() << "\n";
  } else if (json_) {
    out_ << (j.is_discarded() ? r.body : j.dump()) << "\n";
  } else if (!j.is_discarded()) {
    describe(out_, j);
  } else {
    out_ << r.body;
  }
  return exit_code(r.status);
}

int Ctl::call(const std::string& method, const std::string& path, const std::string& body, const std::string& type) {
  if (method == "GET") return print(c_.get(path));
  if (method == "DELETE") return print(c_.del(path));
  return print(c_.post(path, body, type));
}

int Ctl::create(const std::string& file, std::string& id) {
  std::ifstream in(file);
  if (!in) {
    err_ << "gonioctl: cannot read the scan file '" << file << "'\n";
    return kUsage;
  }
  std::ostringstream text;
  text << in.rdbuf();
  const Reply r = c_.post("/v1/scans", text.str(), "application/toml");
  if (r.status == 201) id = r.json().value("id", "");
  return print(r);
}

int Ctl::start(const std::string& id_or_file, bool follow, bool tty) {
  std::string id = id_or_file;
  if (std::filesystem::is_regular_file(id_or_file)) {
    if (int rc = create(id_or_file, id); rc != kOk) return rc;
  }
  // The events from here on: replayed from this id, none missed between the start and the stream.
  std::string from;
  if (follow) {
    const Reply s = c_.get("/v1/status");
    if (s.status != 200) return print(s);
    from = std::to_string(s.json()["daemon"].value("last_event_id", std::uint64_t{0}));
  }
  if (int rc = print(c_.post("/v1/scans/" + id + "/start")); rc != kOk || !follow) return rc;
  std::string final_state;
  const int status = c_.follow(from, [&](const SseEvent& e) {
    const json d = json::parse(e.data, nullptr, false);
    if (d.is_discarded()) return true;
    if (e.type == "view" && d.value("scan", "") == id) {
      if (json_) {
        out_ << d.dump() << "\n";
      } else {
        out_ << (tty ? "\r\033[K" : "") << progress_line(d) << (tty ? "" : "\n") << std::flush;
      }
    } else if ((e.type == "scan" && d.value("id", "") == id) || e.type == "snapshot") {
      std::string state;
      std::string message;
      if (e.type == "snapshot") {  // after a gap: the scan as it is now
        for (const auto& s : d["scans"])
          if (s.value("id", "") == id) state = s.value("state", ""), message = s.value("message", "");
      } else {
        state = d.value("state", "");
        message = d.value("message", "");
      }
      if (ended(state)) {
        final_state = state;
        if (json_) {
          out_ << d.dump() << "\n";
        } else {
          out_ << (tty ? "\n" : "") << id << " " << state << (message.empty() ? "" : ": " + message) << "\n";
        }
        return false;
      }
    }
    return true;
  });
  if (final_state.empty()) {
    err_ << "gonioctl: the event stream ended (HTTP " << status << ") before the scan did\n";
    return status == 200 ? kUnreachable : exit_code(status);
  }
  return final_state == "completed" ? kOk : kScanNotCompleted;
}

int Ctl::frame(const std::string& id, const std::string& n, const std::string& kind, const std::string& to) {
  const Reply r = c_.get("/v1/scans/" + id + "/views/" + n + "/frame." + kind);
  if (r.status != 200) return print(r);
  std::ofstream out(to, std::ios::binary);
  out << r.body;
  if (!out) {
    err_ << "gonioctl: cannot write '" << to << "'\n";
    return kUsage;
  }
  if (json_) out_ << json{{"file", to}, {"bytes", r.body.size()}}.dump() << "\n";
  return kOk;
}

int Ctl::events(const std::string& last_event_id, int count) {
  int seen = 0;
  const int status = c_.follow(last_event_id, [&](const SseEvent& e) {
    const json d = json::parse(e.data, nullptr, false);
    out_ << json{{"id", e.id}, {"event", e.type}, {"data", d.is_discarded() ? json(e.data) : d}}.dump() << "\n"
         << std::flush;
    return count <= 0 || ++seen < count;
  });
  if (status != 200) {
    err_ << "gonioctl: the event stream was refused (HTTP " << status << ")\n";
    return exit_code(status);
  }
  return kOk;
}

}  // namespace gonio::api
