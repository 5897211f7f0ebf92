#include "rigd/rigctl/console.h"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <unistd.h>

#include <atomic>
#include <map>
#include <thread>

#include "rigd/control/control_client.h"

namespace facerig::rigd {
using nlohmann::json;

namespace {

const std::map<std::string, std::string>& Instructions() {
  static const std::map<std::string, std::string> m = {
      {"neutral", "relaxed face, mouth closed, eyes open"},
      {"smile", "closed-mouth smile"},
      {"mouth_stretch", "open the mouth as wide as possible"},
      {"anger", "frown, press the lips together"},
      {"jaw_left", "move the jaw to the left"},
      {"jaw_right", "move the jaw to the right"},
      {"jaw_forward", "push the jaw forward"},
      {"mouth_left", "pull the closed mouth to the left"},
      {"mouth_right", "pull the closed mouth to the right"},
      {"dimpler", "tighten the mouth corners inwards"},
      {"chin_raiser", "push the lower lip and chin up"},
      {"lip_puckerer", "pucker the lips as for a kiss"},
      {"lip_funneler", "funnel the lips as saying 'oo'"},
      {"sadness", "lower the mouth corners, raise the inner brows"},
      {"lip_roll", "roll both lips inwards"},
      {"grin", "broad smile showing the teeth"},
      {"cheek_blowing", "blow the cheeks out, lips closed"},
      {"eye_closed", "close the eyes gently"},
      {"brow_raiser", "raise both eyebrows"},
      {"brow_lower", "lower and knit the brows"},
  };
  return m;
}

std::string Num(const json& j, const char* fmt_str) {
  if (j.is_null()) return "-";
  if (j.is_number()) return fmt::format(fmt::runtime(fmt_str), j.get<double>());
  return j.dump();
}

}  // namespace

std::string ProgressBar(int done, int total, int width) {
  int n = total > 0 ? done * width / total : 0;
  return "[" + std::string(n, '#') + std::string(width - n, '-') + "]";
}

void Console::Render(const std::string& command, int result, const std::string& text, const json& a) {
  if (opt_.json) {
    out_ << json{{"result", result}, {"text", text}, {"arguments", a}}.dump(2) << "\n";
    return;
  }
  (result == kResultSuccess || result == kResultEmpty ? out_ : err_) << text << "\n";
  if (command == "cameras" && a.contains("cameras")) {
    out_ << fmt::format("{:<4} {:<13} {:<16} {:<8} {:>8} {:>9} {:>8} {:>9}  {}\n", "pos", "serial", "model", "state",
                        "battery", "card MB", "lag ms", "offset ms", "problem");
    for (const auto& c : a["cameras"]) {
      out_ << fmt::format("{:<4} {:<13} {:<16} {:<8} {:>8} {:>9} {:>8} {:>9}  {}\n", c["position"].get<std::string>(),
                          c["serial"].get<std::string>(), c["model"].get<std::string>(), c["state"].get<std::string>(),
                          Num(c["battery_percent"], "{:.0f}%"), Num(c["card_free_mb"], "{:.0f}"),
                          Num(c["lag_ms"], "{:.2f}"), Num(c["last_offset_ms"], "{:+.2f}"),
                          c["error"].get<std::string>());
    }
  } else if (command == "preflight" && a.contains("problems")) {
    for (const auto& p : a["problems"]) {
      std::string cam = p["camera"].get<std::string>();
      out_ << fmt::format("  {:<5} {}\n        fix: {}\n", cam.empty() ? "host" : cam, p["problem"].get<std::string>(),
                          p["fix"].get<std::string>());
    }
    if (a.contains("advice")) {
      for (const auto& s : a["advice"]) out_ << "  note: " << s.get<std::string>() << "\n";
    }
  } else if (command == "session-status" && a.contains("expressions")) {
    for (const auto& e : a["expressions"]) {
      out_ << fmt::format("  {:>2}. {:<14} {:<8} takes {}\n", e["ordinal"].get<int>(), e["expression"].get<std::string>(),
                          e["status"].get<std::string>(), e["takes"].get<int>());
    }
  } else if (command == "subject-list" && a.contains("subjects")) {
    for (const auto& s : a["subjects"]) {
      out_ << fmt::format("  {:<12} consent: {:<24} added {}\n", s["subject"].get<std::string>(),
                          s["consent"].get<std::string>(), s["created_at"].get<std::string>());
    }
  } else if ((command == "capture" || command == "retake") && a.contains("errors")) {
    for (const auto& e : a["errors"]) out_ << "  ! " << e.get<std::string>() << "\n";
  } else if (command == "calibrate-lag" && a.contains("lags")) {
    for (auto it = a["lags"].begin(); it != a["lags"].end(); ++it) {
      out_ << fmt::format("  {:<4} lag {:7.3f} ms  sd {:.3f} ms  n={}\n", it.key(), it.value()["lag_ms"].get<double>(),
                          it.value()["stddev_ms"].get<double>(), it.value()["samples"].get<int>());
    }
    for (const auto& p : a["problems"]) out_ << "  ! " << p.get<std::string>() << "\n";
  } else if (command == "events" && a.contains("events")) {
    for (const auto& e : a["events"]) {
      out_ << fmt::format("  {} {:<18} {:<4} {}\n", e["at"].get<std::string>(), e["kind"].get<std::string>(),
                          e["camera"].get<std::string>(), e["message"].get<std::string>());
    }
  } else if (command == "status" && a.is_object()) {
    auto str = [&](const char* k) { return a.contains(k) && a[k].is_string() ? a[k].get<std::string>() : std::string("-"); };
    out_ << fmt::format("  backends     camera {}, trigger {}, feedback {}\n", str("camera_backend"), str("trigger"),
                        str("feedback"));
    out_ << fmt::format("  calibration  {}{}\n", a.value("calibration_id", 0) ? fmt::format("#{}", a.value("calibration_id", 0)) : "none (rigctl calibrate-lag)",
                        a.value("compensate_lag", true) ? ", lag compensation on" : ", lag compensation OFF");
    if (a.contains("session") && a["session"].is_object()) {
      out_ << fmt::format("  session      {} (subject {})\n               {}\n", a["session"].value("name", ""),
                          a["session"].value("subject", ""), a["session"].value("folder", ""));
    } else {
      out_ << "  session      none open (rigctl session start SUBJECT)\n";
    }
    if (a.contains("images") && a["images"].is_object()) {
      std::vector<std::string> parts;
      for (auto it = a["images"].begin(); it != a["images"].end(); ++it) {
        if (it.value().is_number_integer()) parts.push_back(fmt::format("{} {}", it.value().get<int64_t>(), it.key()));
      }
      out_ << fmt::format("  images       {}\n", fmt::join(parts, ", "));
    }
  } else if (command == "list-commands" && a.contains("help")) {
    for (auto it = a["help"].begin(); it != a["help"].end(); ++it) {
      out_ << fmt::format("  {:<18} {}\n", it.key(), it.value().is_string() ? it.value().get<std::string>() : "");
    }
  }
}

int Console::Run(const std::string& command, const json& arguments) {
  auto c = ControlClient::Connect(opt_.address, opt_.token);
  if (!c.ok()) {
    err_ << "rigctl: " << c.error().message << "\n";
    return 3;
  }
  auto r = (*c)->Call(command, arguments);
  if (!r.ok()) {
    err_ << "rigctl: " << r.error().message << "\n";
    return 3;
  }
  Render(command, r->result, r->text, r->arguments);
  return r->result == kResultEmpty ? 0 : r->result;
}

int Console::RunProtocol(const std::string& subject) {
  auto c = ControlClient::Connect(opt_.address, opt_.token);
  if (!c.ok()) {
    err_ << "rigctl: " << c.error().message << "\n";
    return 3;
  }
  auto status = (*c)->Call("session-status");
  if (!status.ok()) return 3;
  if (status->result == kResultEmpty) {
    if (subject.empty()) {
      err_ << "rigctl: no open session; give --subject or run: rigctl session start SUBJECT\n";
      return 1;
    }
    auto pre = (*c)->Call("preflight");
    if (!pre.ok()) return 3;
    if (pre->result != kResultSuccess) {
      Render("preflight", pre->result, pre->text, pre->arguments);
      return 1;
    }
    auto st = (*c)->Call("session-start", {{"subject", subject}});
    if (!st.ok() || st->result != kResultSuccess) {
      err_ << (st.ok() ? st->text : st.error().message) << "\n";
      return 1;
    }
    out_ << st->text << "\n";
    status = (*c)->Call("session-status");
    if (!status.ok()) return 3;
  }
  // Download progress from the event stream, on stderr when it is a terminal.
  std::atomic<bool> stop{false};
  std::thread progress;
  bool tty = isatty(STDERR_FILENO) && !opt_.json;
  if (tty) {
    progress = std::thread([&] {
      // A stream that ends with `lagged` (this console fell behind) resumes after the last event it saw.
      int64_t since = -1;
      while (!stop) {
        auto sub = ControlClient::Connect(opt_.address, opt_.token);
        if (!sub.ok()) return;
        bool lagged = false;
        (void)(*sub)->Subscribe(
            [&](const json& ev) {
              if (stop) return false;
              const std::string kind = ev.value("event", "");
              if (kind == "lagged") {
                since = ev.value("resume_id", since);
                lagged = true;
                return false;
              }
              since = ev.value("id", since);
              if (kind == "download") {
                err_ << fmt::format("\r    downloading {} {}/{}   ", ProgressBar(ev["done"], ev["total"], 30),
                                    ev["done"].get<int>(), ev["total"].get<int>())
                     << std::flush;
              }
              return true;
            },
            since);
        if (!lagged) return;
      }
    });
  }
  const json exprs = status->arguments["expressions"];
  const int total = static_cast<int>(exprs.size());
  int done = 0, images = 0;
  json summary = json::array();
  for (const auto& e : exprs) {
    std::string name = e["expression"];
    if (e["status"] == "done") {
      ++done;
      continue;
    }
    int takes = e["takes"];
    std::string last_status = "skipped";
    double spread = -1;
    for (int attempt = 0; attempt <= opt_.max_retakes; ++attempt) {
      if (!opt_.yes) {
        auto it = Instructions().find(name);
        out_ << fmt::format("\n{} {}/{}  next: {} ({})\n  Enter = capture, s = skip, q = quit > ", ProgressBar(done, total),
                            done, total, name, it == Instructions().end() ? "" : it->second)
             << std::flush;
        std::string line;
        if (!std::getline(in_, line) || line == "q") {
          stop = true;
          if (progress.joinable()) progress.detach();
          out_ << "stopped; the session stays open (rigctl protocol run continues it)\n";
          return 1;
        }
        if (line == "s") break;
      }
      auto r = (*c)->Call(takes > 0 ? "retake" : "capture", {{"expression", name}});
      if (tty) err_ << "\r" << std::string(60, ' ') << "\r";
      if (!r.ok()) {
        err_ << "rigctl: " << r.error().message << "\n";
        stop = true;
        if (progress.joinable()) progress.detach();
        return 3;
      }
      ++takes;
      out_ << "  " << r->text << "\n" << std::flush;
      if (r->result != kResultSuccess && !r->arguments.contains("status")) break;  // refused (disk, session)
      last_status = r->arguments.value("status", "failed");
      spread = r->arguments.value("spread_ms", -1.0);
      images += r->arguments.value("verified", 0);
      if (!r->arguments.value("retake_recommended", false)) break;
      if (attempt == opt_.max_retakes) break;
      if (!opt_.yes) {
        out_ << "  retake? [Y/n] > " << std::flush;
        std::string line;
        if (!std::getline(in_, line) || line == "n") break;
      } else {
        out_ << "  retaking (recommended)\n";
      }
    }
    if (last_status == "complete") ++done;
    summary.push_back({{"expression", name}, {"status", last_status}, {"takes", takes}, {"spread_ms", spread}});
    if (opt_.yes && !opt_.json) out_ << fmt::format("{} {}/{}\n", ProgressBar(done, total), done, total) << std::flush;
  }
  stop = true;
  if (progress.joinable()) progress.detach();  // ends with the process; the stream has no more events to wait on
  auto fin = (*c)->Call("session-status");
  if (opt_.json) {
    out_ << json{{"done", done}, {"total", total}, {"images_verified", images}, {"captures", summary}}.dump(2) << "\n";
  } else {
    out_ << fmt::format("\nprotocol: {}/{} expressions complete, {} images verified this run\n", done, total, images);
    if (fin.ok()) Render("session-status", fin->result, fin->text, fin->arguments);
  }
  return done == total ? 0 : 1;
}

}  // namespace facerig::rigd
