#include "hw_sim/render/render_cli.h"

#include <fmt/format.h>

#include "common/base/time.h"
#include "common/config/config_reader.h"
#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"
#include "hw_sim/render/render_source.h"
#include "common/camera/rig_io.h"

namespace facerig::sim {

int RunRenderCli(const RenderCliOptions& o, std::ostream& out, std::ostream& err) {
  auto reader = ConfigReader::Load(o.rig_file);
  if (!reader.ok()) {
    err << "hwsim-render: " << reader.error().ToString() << "\n";
    return 2;
  }
  RigSpec rig = ReadRigSpec(*reader, false);
  if (Status st = reader->Finish(); !st.ok()) {
    err << "hwsim-render: " << st.error().message << "\n";
    return 2;
  }
  RenderSourceOptions ro;
  ro.ict_dir = o.ict_dir.empty() ? DefaultIctDir() : o.ict_dir;
  ro.expressions_file = o.expressions_file;
  ro.image_scale = o.scale;
  ro.levels = o.levels;
  ro.supersample = o.supersample;
  ro.truth_texture = o.texture;
  MonoNs t0 = NowMono();
  auto src = RenderSource::Create(rig, ro);
  if (!src.ok()) {
    err << "hwsim-render: " << src.error().ToString() << "\n";
    return 1;
  }
  Scene scene{fmt::format("SIM{:04d}", o.subject_seed % 10000), o.expression, o.subject_seed, o.take};
  auto s3 = (*src)->SceneFor(scene);
  if (!s3.ok()) {
    err << "hwsim-render: " << s3.error().ToString() << "\n";
    return 1;
  }
  out << fmt::format("subject {} ({}), {}: {} dense vertices, {} triangles ({:.1f} s)\n", scene.subject,
                     (*s3)->subject().gender, o.expression, (*s3)->dense().positions.rows(),
                     (*s3)->dense().triangles.rows(), NsToMs(NowMono() - t0) / 1e3);
  std::vector<Image8> views;
  const auto& cams = (*src)->cameras();

  for (const RigCamera& c : cams) {
    if (!PositionChosen(c.name, o.views)) continue;
    MonoNs t = NowMono();
    Image8 img = (*s3)->renderer().Render(c, (*src)->shot_options(c.index, scene));
    auto jpeg = CameraJpeg(img, c.model, c.serial, "2026:01:01 00:00:00");
    if (!jpeg.ok() || !AtomicWriteFile(o.out / "images" / ImageName(c), *jpeg).ok()) {
      err << "hwsim-render: cannot write view " << c.name << "\n";
      return 1;
    }
    out << fmt::format("\r  view {:2d}/{} {} {}x{} {:.0f} ms   ", c.index + 1, cams.size(), c.name, c.width, c.height,
                       NsToMs(NowMono() - t))
        << std::flush;
    views.push_back(std::move(img));
  }
  out << "\n";
  if (views.empty()) {
    err << "hwsim-render: no camera position starts with any of the --views given\n";
    return 2;
  }
  Image8 sheet = ContactSheet(views, 10, 240);
  auto sj = EncodeJpegRgb(sheet.rgb, sheet.width, sheet.height, 88);
  if (!sj.ok() || !AtomicWriteFile(o.out / "contact_sheet.jpg", *sj).ok()) {
    err << "hwsim-render: cannot write the contact sheet\n";
    return 1;
  }
  if (Status st = (*src)->WriteTruthFor(scene, o.out / "truth"); !st.ok()) {
    err << "hwsim-render: ground truth: " << st.error().ToString() << "\n";
    return 1;
  }
  out << fmt::format("wrote {} ({:.1f} s)\n", o.out.string(), NsToMs(NowMono() - t0) / 1e3);
  return 0;
}

}  // namespace facerig::sim
