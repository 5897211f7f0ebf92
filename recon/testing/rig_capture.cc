#include "recon/testing/rig_capture.h"

#include <filesystem>
#include <stdexcept>

#include "common/config/config_reader.h"
#include "common/rig/rig_spec.h"
#include "hw_sim/render/rig_layout.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon::testing {

std::vector<RigCamera> RigCapture::Cameras() const {
  std::vector<RigCamera> cams;
  for (const auto& p : photos) cams.push_back(p.camera);
  return cams;
}

std::vector<RigCamera> DesignRigCameras() {
  auto r = ConfigReader::Load(std::filesystem::path(FACERIG_SOURCE_DIR_RECON) / "config/rig.json");
  if (!r.ok()) throw std::runtime_error(r.error().ToString());
  return sim::NominalRigCameras(ReadRigSpec(*r, false), sim::RigTarget(World().model));
}

RigCapture RenderRigCapture(uint64_t seed, const std::string& expression, double scale, int levels) {
  const auto& w = World();
  auto r = ConfigReader::Load(std::filesystem::path(FACERIG_SOURCE_DIR_RECON) / "config/rig.json");
  if (!r.ok()) throw std::runtime_error(r.error().ToString());
  RigSpec rig = ReadRigSpec(*r, false);
  const Eigen::Vector3d target = sim::RigTarget(w.model);
  RigCapture c;
  sim::SceneOptions so{levels};
  c.scene = std::make_unique<sim::Scene3d>(w.model, sim::MakeSubject(seed, 100, "", so.realism),
                                           sim::FindExpression(w.expressions, expression), so);
  sim::RenderOptions ro;
  ro.seed = seed;
  double fsum = 0;
  int nf = 0;
  for (const auto& cam0 : sim::MakeRigCameras(rig, target)) {
    RigCamera cam = cam0.Scaled(scale);
    sim::Image8 img = c.scene->renderer().Render(cam, ro);
    c.photos.push_back(Photo{cam, img.width, img.height, img.rgb});
    if (cam.name[0] == 'F') {
      fsum += cam.ToCamera(target).z() / cam.fx;
      ++nf;
    }
  }
  c.footprint_mm = fsum / nf;
  return c;
}

}  // namespace facerig::recon::testing
