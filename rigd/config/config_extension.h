// What a plug-in backend (rigd/backend/rig_backend.h) adds to rigd.json: its name as a value of the
// `backends` fields it implements, and its own top-level section ("sim": {...}), parsed and checked by the
// backend. rigd's config library knows the built-in names only (gphoto2, gpio, usb, libusb, none); a
// plug-in registers this once, before any config is loaded, through RegisterBackend().
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/config/config_reader.h"

namespace facerig::rigd {

// A plug-in's parsed section. Each backend derives its own and reads it back with
// DaemonConfig::Section<T>(key).
struct ConfigSection {
  virtual ~ConfigSection() = default;
};

struct ConfigExtension {
  std::string backend;  // the name in `backends` ("sim"); also the section's key
  // Which `backends` fields it can fill. A plug-in's parts share its world, so the config requires its
  // camera backend wherever any of its other parts is named.
  bool camera = false, trigger = false, feedback = false, stage = false, usb_control = false;
  bool trigger_uses_lines = false;  // its trigger needs the rig file's release lines (like gpio)
  // Parses the section (`node` null when the file has none: defaults). Problems go to `reader` with
  // line and field; paths in it resolve against `config_dir`. Returns the parsed section even with
  // errors recorded (the load fails on them).
  std::function<std::shared_ptr<const ConfigSection>(ConfigReader& reader, const ConfigReader::Node* node,
                                                     const std::filesystem::path& config_dir)>
      parse;
};

// Registers `e` for every later LoadDaemonConfig (thread-safe; a second registration of the same name
// replaces the first).
void RegisterConfigExtension(ConfigExtension e);
// The registered extensions, by backend name.
std::vector<ConfigExtension> ConfigExtensions();

}  // namespace facerig::rigd
