// rigctl: the operators' console for rigd. Parses arguments and calls rigd/rigctl's Console.
#include <CLI/CLI.hpp>
#include <cstdlib>
#include <fstream>
#include <iostream>

#include "rigd/rigctl/console.h"

int main(int argc, char** argv) {
  using nlohmann::json;
  CLI::App app{"rigctl: operators' console of rigd (the facerig capture daemon)"};
  app.require_subcommand(1);
  facerig::rigd::ConsoleOptions o;
  const char* env = std::getenv("RIGD_SOCKET");
  o.address = env ? env : "/run/rigd/rigd.sock";
  std::string token_file;
  app.add_option("-S,--socket", o.address, "rigd control socket, or tcp:127.0.0.1:PORT (env RIGD_SOCKET)")
      ->capture_default_str();
  app.add_option("--token-file", token_file, "token for a TCP address");
  app.add_flag("--json", o.json, "print rigd's JSON reply (for scripts)");

  std::string command;
  json args = json::object();
  auto simple = [&](const std::string& name, const std::string& help, const std::string& rigd_command) {
    auto* s = app.add_subcommand(name, help);
    s->callback([&command, rigd_command] { command = rigd_command; });
    return s;
  };
  simple("status", "daemon, session and image counts", "status");
  simple("cameras", "table of the 68 bodies: serial, position, battery, card, lag, last offset", "cameras");
  simple("preflight", "check every body, setting, battery, card and the disk", "preflight");
  simple("list-commands", "what rigd understands", "list-commands");

  auto* subject = app.add_subcommand("subject", "subjects (pseudonymous ids)");
  subject->require_subcommand(1);
  std::string sid, consent, gender, occupation;
  int age = -1;
  bool personal = false;
  auto* sadd = subject->add_subcommand("add", "add a subject");
  sadd->add_option("id", sid, "pseudonymous id, e.g. S0001 (never a name)")->required();
  sadd->add_option("--consent", consent, "consent scope the subject signed, e.g. research")->required();
  sadd->add_option("--age", age, "optional");
  sadd->add_option("--gender", gender, "optional");
  sadd->add_option("--occupation", occupation, "optional");
  sadd->callback([&] {
    command = "subject-add";
    args = {{"subject", sid}, {"consent", consent}, {"gender", gender}, {"occupation", occupation}};
    if (age >= 0) args["age"] = age;
  });
  auto* slist = subject->add_subcommand("list", "list subjects");
  slist->add_flag("--include-personal", personal, "also age, gender, occupation");
  slist->callback([&] {
    command = "subject-list";
    args = {{"include_personal", personal}};
  });

  auto* session = app.add_subcommand("session", "sessions");
  session->require_subcommand(1);
  bool force = false;
  auto* sstart = session->add_subcommand("start", "open a session for a subject (needs a passing preflight)");
  sstart->add_option("subject", sid)->required();
  sstart->add_flag("--force", force, "start without a passing pre-flight (logged)");
  sstart->callback([&] {
    command = "session-start";
    args = {{"subject", sid}, {"force", force}};
  });
  session->add_subcommand("close", "close the open session")->callback([&] { command = "session-close"; });
  session->add_subcommand("status", "the open session's expressions")->callback([&] { command = "session-status"; });

  std::string expression;
  auto* cap = app.add_subcommand("capture", "capture one expression of the open session");
  cap->add_option("expression", expression)->required();
  cap->callback([&] {
    command = "capture";
    args = {{"expression", expression}};
  });
  auto* ret = app.add_subcommand("retake", "another take of an expression");
  ret->add_option("expression", expression)->required();
  ret->callback([&] {
    command = "retake";
    args = {{"expression", expression}};
  });

  int shots = 10;
  auto* cal = app.add_subcommand("calibrate-lag", "measure each body's shutter lag with test shots");
  cal->add_option("--shots", shots, "test shots")->capture_default_str();
  cal->callback([&] {
    command = "calibrate-lag";
    args = {{"shots", shots}};
  });

  int target_first = 0, target_count = 1;
  auto* tgt = app.add_subcommand("calibrate-rig", "photograph the calibration target (then: recon calibrate)");
  tgt->add_option("--first", target_first, "placement number of the first photo set (0 starts a new run)")
      ->capture_default_str();
  tgt->add_option("--placements", target_count, "placements to capture back to back")->capture_default_str();
  tgt->callback([&] {
    command = "calibrate-rig";
    args = {{"first", target_first}, {"placements", target_count}};
  });

  int board_first = 0, board_shots = 8;
  auto* brd = app.add_subcommand("calibrate-intrinsics",
                                 "photograph the intrinsics board before each body (then: recon calibrate-intrinsics)");
  brd->add_option("--first", board_first, "shot number of the first (0 starts a new run)")->capture_default_str();
  brd->add_option("--shots", board_shots, "shots: the board at a new tilt and place in each body's view each time")
      ->capture_default_str();
  brd->callback([&] {
    command = "calibrate-intrinsics";
    args = {{"first", board_first}, {"shots", board_shots}};
  });

  std::string on_off;
  auto* comp = app.add_subcommand("compensation", "lag compensation on|off");
  comp->add_option("state", on_off)->required()->check(CLI::IsMember({"on", "off"}));
  comp->callback([&] {
    command = "set-compensation";
    args = {{"enabled", on_off == "on"}};
  });

  int limit = 30;
  auto* conf = app.add_subcommand("config", "rigd's config file");
  conf->require_subcommand(1);
  conf->add_subcommand("test", "validate the file on disk without applying it")->callback([&] {
    command = "config-test";
  });
  conf->add_subcommand("reload", "apply the file (a bad one keeps the running config)")->callback([&] {
    command = "config-reload";
  });

  auto* ev = app.add_subcommand("events", "the audit log");
  ev->add_option("--limit", limit)->capture_default_str();
  ev->callback([&] {
    command = "events";
    args = {{"limit", limit}};
  });

  std::string protocol_subject;
  bool protocol = false;
  auto* proto = app.add_subcommand("protocol", "the 20-expression protocol");
  proto->require_subcommand(1);
  auto* prun = proto->add_subcommand("run", "walk the pending expressions with prompts and progress");
  prun->add_option("--subject", protocol_subject, "open a session for this subject first (after pre-flight)");
  prun->add_flag("-y,--yes", o.yes, "no prompts; retake automatically when recommended");
  prun->add_option("--max-retakes", o.max_retakes)->capture_default_str();
  prun->callback([&] { protocol = true; });

  std::string fault_kind, fault_camera;
  int fault_count = 1;
  double fault_factor = 0.05;
  double fault_shift_ms = 0, fault_delay_ms = 0;
  auto* simc = app.add_subcommand("sim", "simulated rig only");
  simc->require_subcommand(1);
  auto* sf = simc->add_subcommand("fault", "inject a fault");
  sf->add_option("kind", fault_kind,
                 "disconnect hang corrupt_file missed_trigger card_full host_disk_full slow_bus wrong_serial "
                 "lag_shift slow_card")
      ->required();
  sf->add_option("camera", fault_camera, "serial or position");
  sf->add_option("--count", fault_count);
  sf->add_option("--factor", fault_factor, "slow_bus: fraction of the bus bandwidth left");
  sf->add_option("--shift-ms", fault_shift_ms, "lag_shift: added to the body's lag (ms)");
  sf->add_option("--delay-ms", fault_delay_ms, "slow_card: added to each affected shot's card write (ms)");
  sf->callback([&] {
    command = "sim-fault";
    args = {{"kind", fault_kind},     {"camera", fault_camera},     {"count", fault_count},
            {"factor", fault_factor}, {"shift_ms", fault_shift_ms}, {"delay_ms", fault_delay_ms}};
  });
  simc->add_subcommand("clear", "clear all faults")->callback([&] { command = "sim-clear"; });

  CLI11_PARSE(app, argc, argv);
  if (!token_file.empty()) {
    std::ifstream in(token_file);
    std::getline(in, o.token);
  }
  facerig::rigd::Console console(o, std::cin, std::cout, std::cerr);
  if (protocol) return console.RunProtocol(protocol_subject);
  return console.Run(command, args);
}
