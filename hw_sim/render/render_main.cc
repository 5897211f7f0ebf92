// hwsim-render: renders one synthetic subject in one expression as the 68-camera rig sees it, with
// its ground truth and a contact sheet of all views.
//   hwsim-render --out DIR [--seed 7] [--expression smile] [--scale 0.125] [--levels 2] [--views F]
#include <CLI/CLI.hpp>
#include <iostream>

#include "hw_sim/render/render_cli.h"

int main(int argc, char** argv) {
  CLI::App app{"hwsim-render: render a synthetic subject with the simulated 68-camera rig"};
  facerig::sim::RenderCliOptions o;
  app.add_option("-o,--out", o.out, "output folder (images/, truth/, contact_sheet.jpg)")->required();
  app.add_option("--seed", o.subject_seed, "subject seed")->capture_default_str();
  app.add_option("--expression", o.expression, "one of config/expressions.json")->capture_default_str();
  app.add_option("--take", o.take, "take number (each take has its own head pose and performance)")->capture_default_str();
  app.add_option("--scale", o.scale, "image scale (1 = 8688x5792 / 5184x3456)")->capture_default_str();
  app.add_option("--levels", o.levels, "skin subdivision levels (4 = full setting, >= 1 M vertices)")->capture_default_str();
  app.add_option("--supersample", o.supersample, "samples per pixel axis")->capture_default_str();
  app.add_option("--texture", o.texture, "ground-truth map size (px)")->capture_default_str();
  app.add_option("--rig", o.rig_file, "rig config")->capture_default_str();
  app.add_option("--expressions", o.expressions_file, "expression definitions")->capture_default_str();
  app.add_option("--views", o.views, "render only positions starting with these (F = the 30 frontal DSLRs); default all")
      ->delimiter(',');
  app.add_option("--ict", o.ict_dir, "ICT FaceKit folder (default ../shared/ict-facekit, env FACERIG_ICT_DIR)");
  CLI11_PARSE(app, argc, argv);
  return facerig::sim::RunRenderCli(o, std::cout, std::cerr);
}
