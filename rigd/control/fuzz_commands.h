// Commands for the control fuzz targets: handlers that read their arguments the way rigd's do (the
// Arg* helpers, both command kinds, a handler whose JSON access throws).
#pragma once

#include <string>

#include "rigd/control/protocol.h"

namespace facerig::rigd {

inline void RegisterFuzzCommands(CommandRegistry& reg) {
  reg.Register(
      "capture", "",
      [](const nlohmann::json& a) {
        auto e = ArgString(a, "expression");
        if (!e.ok()) return Response::Error(e.error().message);
        return Response::Ok("captured " + *e);
      },
      CommandKind::kRig);
  reg.Register(
      "calibrate-lag", "",
      [](const nlohmann::json& a) {
        auto n = ArgInt(a, "shots", 10, 1, 1000);
        if (!n.ok()) return Response::Error(n.error().message);
        return Response::Ok("shots", {{"shots", *n}});
      },
      CommandKind::kRig);
  reg.Register("set-compensation", "", [](const nlohmann::json& a) {
    auto b = ArgBool(a, "enabled");
    if (!b.ok()) return Response::Error(b.error().message);
    return Response::Ok(*b ? "on" : "off");
  });
  reg.Register("status", "", [](const nlohmann::json& a) { return Response::Ok("ok", {{"echo", a}}); });
  reg.Register("throws", "", [](const nlohmann::json& a) -> Response {
    return Response::Ok(a.at("missing").get<std::string>());  // json exceptions escape the handler
  });
}

}  // namespace facerig::rigd
