// The hwsim-render command behind its argument parsing.
#pragma once

#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

namespace facerig::sim {

struct RenderCliOptions {
  std::filesystem::path out;
  uint64_t subject_seed = 7;
  std::string expression = "neutral";
  uint64_t take = 0;  // which take: head pose and performance differ per take
  double scale = 0.125;
  int levels = 2;
  int supersample = 2;
  int texture = 1024;
  std::filesystem::path rig_file = "config/rig.json";
  std::filesystem::path expressions_file = "config/expressions.json";
  std::filesystem::path ict_dir;  // empty: DefaultIctDir()
  std::vector<std::string> views;  // positions to render, by prefix ("F", "F1", "S03"); empty = all 68
};

// Writes OUT/images/<position>_<serial>.jpg (68, or the chosen views), OUT/truth/ (see WriteTruth) and OUT/contact_sheet.jpg.
int RunRenderCli(const RenderCliOptions& options, std::ostream& out, std::ostream& err);

}  // namespace facerig::sim
