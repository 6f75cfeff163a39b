// gonioctl: goniod's command-line client. Every route of its API over TCP or the Unix socket;
// what each command does is gonio::api::Ctl's (ctl.h, with the exit codes).
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <iostream>

#include <CLI/CLI.hpp>

#include "gonio/api/ctl.h"
#include "gonio/api/server.h"
#include "gonio/base/input.h"
#include "gonio/daemon/daemon_config.h"

namespace ga = gonio::api;

int main(int argc, char** argv) {
  CLI::App app{"gonioctl: controls goniod over its API (exit codes: gonioctl --help, README)"};
  app.footer(
      "Exit codes: 0 done (--follow: the scan completed), 1 refused by goniod, 2 usage, 3 goniod unreachable,\n"
      "4 unauthorized, 5 not found, 6 goniod failed (5xx), 7 --follow: the scan ended paused, aborted or failed.");
  app.require_subcommand(1);
  ga::Endpoint e;
  std::string socket, token_file;
  bool json_output = false;
  app.add_option("--socket", socket, "goniod's Unix socket (no token needed) instead of TCP");
  app.add_option("--host", e.host, "goniod's address (default 127.0.0.1)");
  app.add_option("--port", e.port, "goniod's port (default 7341)")->check(CLI::Range(1, 65535));
  app.add_flag("--tls", e.tls, "TCP over TLS (https), verifying goniod's certificate and name");
  app.add_option("--ca-file", e.ca_file, "with --tls: the CA certificate(s) to trust (PEM; default: the system's)")
      ->check(CLI::ExistingFile);
  app.add_flag("--insecure-plaintext", e.insecure_plaintext,
               "send the token over plain HTTP to an address off loopback (refused otherwise)");
  app.add_option("--token-file", token_file,
                 "the bearer token's file (default: $GONIO_TOKEN, else the state directory's api-token)");
  app.add_flag("--json", json_output, "print goniod's JSON replies, one a line, for scripts");

  std::string id, n, file, axis, camera, light, out_file, last_event_id;
  double degrees = 0, exposure_ms = 0;
  int frames = 5, count = 0;
  double step = 4;
  bool follow = false, exr = false, no_darks = false;

  auto* status = app.add_subcommand("status", "goniod, the rig's axes, the active and queued scans");
  auto* events = app.add_subcommand("events", "print the event stream as JSON lines");
  events->add_option("--last-event-id", last_event_id, "replay from after this event id");
  events->add_option("--count", count, "stop after this many events (0: never)");
  auto* openapi = app.add_subcommand("openapi", "print the API's OpenAPI document");
  auto* audit = app.add_subcommand("audit", "the audit trail, newest first: who called what, and how it ended (admin)");
  std::string audit_route;
  long long audit_before = 0;
  double audit_since = 0;
  int audit_limit = 50;
  audit->add_option("--route", audit_route, "only this route, as the OpenAPI document names it (/v1/scans/{id}/start)");
  audit->add_option("--since", audit_since, "only entries from this time on (seconds since the epoch)");
  audit->add_option("--before", audit_before, "entries older than this entry id (the next page)");
  audit->add_option("--limit", audit_limit, "entries at most")->check(CLI::Range(1, 1000));

  auto* rig = app.add_subcommand("rig", "the rig by hand (refused while a scan runs, except estop)");
  rig->require_subcommand(1);
  auto* home = rig->add_subcommand("home", "home the gantry");
  auto* estop = rig->add_subcommand("estop", "e-stop the gantry");
  auto* clear = rig->add_subcommand("clear", "clear faults and the e-stop");
  auto* jog = rig->add_subcommand("jog", "jog one axis");
  jog->add_option("axis", axis, "the axis's name in the rig file")->required();
  jog->add_option("degrees", degrees, "the angle to jog by")->required();
  auto* move = rig->add_subcommand("move", "move camera and light along directions from the object's centre");
  move->add_option("--camera", camera, "x,y,z")->required();
  move->add_option("--light", light, "x,y,z")->required();
  auto* capture = rig->add_subcommand("capture", "an HDR capture at the present pose");
  capture->add_option("--exposure-ms", exposure_ms, "the middle exposure (0: the rig's)");
  capture->add_option("--frames", frames, "frames in the bracket");
  capture->add_option("--step", step, "exposure ratio between frames");
  capture->add_flag("--no-darks", no_darks, "no dark frames");

  auto* scan = app.add_subcommand("scan", "scans");
  scan->require_subcommand(1);
  auto* list = scan->add_subcommand("list", "every scan");
  auto* create = scan->add_subcommand("create", "create a scan from a spec file (config/scan.toml)");
  create->add_option("file", file, "the scan spec (TOML)")->required();
  auto* start = scan->add_subcommand("start", "start a scan: an id, or a spec file created first");
  start->add_option("scan", id, "scan id or spec file")->required();
  start->add_flag("--follow", follow, "show its progress until it ends");
  std::map<std::string, CLI::App*> by_id;
  for (const char* verb : {"show", "validate", "pause", "resume", "abort", "delete", "views"}) {
    by_id[verb] = scan->add_subcommand(verb, std::string(verb) + " a scan");
    by_id[verb]->add_option("scan", id, "scan id")->required();
  }
  auto* frame = scan->add_subcommand("frame", "save a view's frame (PNG, or --exr the radiance)");
  frame->add_option("scan", id, "scan id")->required();
  frame->add_option("view", n, "view index from 0")->required();
  frame->add_option("-o,--output", out_file, "file to write")->required();
  frame->add_flag("--exr", exr, "the HDR radiance (OpenEXR) instead of the middle frame (PNG)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& err) {
    return app.exit(err) == 0 ? 0 : ga::kUsage;
  }

  if (!e.ca_file.empty()) e.tls = true;
  try {
    if (!socket.empty()) {
      e.socket = socket;
    } else if (!token_file.empty()) {
      std::ifstream in(token_file);
      if (!std::getline(in, e.token)) {
        std::cerr << "gonioctl: cannot read a token from '" << token_file << "'\n";
        return ga::kUsage;
      }
    } else if (const char* t = std::getenv("GONIO_TOKEN"); t && *t) {
      e.token = t;
    } else {
      std::ifstream in(ga::default_token_file(gonio::daemon::default_state_dir()));
      std::getline(in, e.token);  // none: GETs work, mutating calls get 401 (exit 4) saying why
    }
    ga::Client client(e);
    ga::Ctl ctl(client, json_output, std::cout, std::cerr);
    using nlohmann::json;

    if (*status) return ctl.call("GET", "/v1/status");
    if (*openapi) return ctl.call("GET", "/v1/openapi.json");
    if (*audit) {
      std::string q = "/v1/audit?limit=" + std::to_string(audit_limit);
      if (audit_before > 0) q += "&before=" + std::to_string(audit_before);
      if (audit_since > 0) q += "&since=" + std::to_string(audit_since);
      if (!audit_route.empty()) q += "&route=" + gonio::api::query_escaped(audit_route);
      return ctl.call("GET", q);
    }
    if (*events) return ctl.events(last_event_id, count);
    if (*home) return ctl.call("POST", "/v1/rig/home");
    if (*estop) return ctl.call("POST", "/v1/rig/estop");
    if (*clear) return ctl.call("POST", "/v1/rig/clear");
    if (*jog) return ctl.call("POST", "/v1/rig/jog", json{{"axis", axis}, {"degrees", degrees}}.dump());
    if (*move) {
      json body;
      try {
        body = {{"camera", gonio::base::parse_numbers(camera, "--camera")},
                {"light", gonio::base::parse_numbers(light, "--light")}};
      } catch (const std::invalid_argument& err) {
        std::cerr << "gonioctl: " << err.what() << "\n";
        return ga::kUsage;
      }
      return ctl.call("POST", "/v1/rig/move", body.dump());
    }
    if (*capture)
      return ctl.call(
          "POST", "/v1/rig/capture",
          json{{"exposure_ms", exposure_ms}, {"hdr_frames", frames}, {"hdr_step", step}, {"dark_frames", !no_darks}}
              .dump());
    if (*list) return ctl.call("GET", "/v1/scans");
    if (*create) return ctl.create(file, id);
    if (*start) return ctl.start(id, follow, isatty(STDOUT_FILENO) && !json_output);
    if (*frame) return ctl.frame(id, n, exr ? "exr" : "png", out_file);
    if (*by_id["show"]) return ctl.call("GET", "/v1/scans/" + id);
    if (*by_id["views"]) return ctl.call("GET", "/v1/scans/" + id + "/views");
    if (*by_id["delete"]) return ctl.call("DELETE", "/v1/scans/" + id);
    for (const char* verb : {"validate", "pause", "resume", "abort"})
      if (*by_id[verb]) return ctl.call("POST", "/v1/scans/" + id + "/" + verb);
    std::cerr << "gonioctl: no command\n";
    return ga::kUsage;
  } catch (const ga::TransportError& err) {
    std::cerr << "gonioctl: " << err.what() << "\n";
    return ga::kUnreachable;
  }
}
