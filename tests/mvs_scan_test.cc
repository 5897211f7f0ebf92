// Multi-view stereo from rendered photos against the simulator's dense truth (issue #15's scan bars),
// at test scale: hw_sim subjects (out-of-model shape, the take's own head pose and expression)
// photographed by the 68 rig cameras at 1/16 resolution, reconstructed by recon/mvs (PatchMatch here,
// fusion and Poisson meshing by Debian's colmap), scored DTU-style by recon/eval.
// Bars, in the frontal cameras' pixel footprint f (distance to the rig centre / focal length):
// accuracy median <= 0.5 f and p90 <= 2 f; completeness (the area of the observed face-region truth
// within 2 f of the scan) >= 95 %. Coverage pictures (green covered, red not) and scan_error.json are
// left in each workspace (build/test-tmp/mvs_scan_<seed>_<expression>/).
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "common/camera/photo.h"
#include "common/image/image_io.h"
#include "recon/eval/scan_error.h"
#include "recon/geom/surface_index.h"
#include "recon/mvs/colmap_runner.h"
#include "recon/mvs/mvs.h"
#include "recon/testing/rig_capture.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

TEST(MvsScan, RenderedCapturesMeetTheScanBars) {
  const Template& tmpl = testing::SharedTemplate();
  for (const auto& [seed, expression] :
       std::vector<std::pair<uint64_t, std::string>>{{601, "neutral"}, {602, "smile"}}) {
    testing::RigCapture cap = testing::RenderRigCapture(seed, expression, 1.0 / 16);
    fs::path ws = fs::path(FACERIG_BINARY_DIR) / "test-tmp" / fmt::format("mvs_scan_{}_{}", seed, expression);
    MvsOptions o;
    Mesh scan;
    fs::remove_all(ws);
    auto rep = RunMvs(cap.photos, ws, o, &scan);
    ASSERT_TRUE(rep.ok()) << rep.error().ToString();
    ASSERT_TRUE(WriteMesh(ws / "scan.ply", scan).ok());
    // The workspace is COLMAP's: its model converter reads the sparse model (with the tracks).
    fs::create_directories(ws / "sparse_bin");
    auto conv = RunColmap("colmap",
                          {"model_converter",
                           {"--input_path", (ws / "sparse").string(), "--output_path", (ws / "sparse_bin").string(),
                            "--output_type", "BIN"}},
                          ws / "logs/model_converter.log");
    EXPECT_TRUE(conv.ok()) << conv.error().ToString();
    const auto& dense = cap.scene->dense();
    ScanErrorOptions eo;
    eo.complete_within_mm = 2 * cap.footprint_mm;
    const std::vector<RigCamera> cams = cap.Cameras();
    const auto& rm = cap.scene->render_mesh();
    std::vector<char> observed =
        TruthObservability(dense.positions, dense.normals, cams, rm.positions, rm.triangles, 2);
    auto e =
        CompareScanToTruth(tmpl, scan.V, scan.F, dense.positions, dense.triangles, cap.scene->base_mm(), observed, eo);
    ASSERT_TRUE(e.ok()) << e.error().ToString();
    std::printf(
        "seed %lu %s at 1/16: footprint %.3f mm; accuracy median %.3f p90 %.3f mm; completeness %.3f "
        "(median %.3f mm); %zu fused points, %d scan vertices; depth %.1f s, fusion %.1f s, mesh %.1f s\n",
        static_cast<unsigned long>(seed), expression.c_str(), cap.footprint_mm, e->accuracy_median_mm,
        e->accuracy_p90_mm, e->completeness_fraction, e->completeness_median_mm, rep->fused_points, rep->scan_vertices,
        rep->depth_seconds, rep->fusion_seconds, rep->mesh_seconds);
    // Coverage pictures: the observed face-region truth seen from a frontal and a side camera, green
    // where the scan is within the completeness distance, red where it is not.
    SurfaceIndex scan_index(scan.V, scan.F);
    std::vector<char> covered(dense.positions.rows(), 0);
    for (int i = 0; i < dense.positions.rows(); ++i) {
      auto sp = scan_index.Closest(dense.positions.row(i).transpose(), 20);
      covered[i] = sp.found && sp.distance <= eo.complete_within_mm;
    }
    for (const char* view : {"F14", "S04", "S23"}) {
      const Photo* f = nullptr;
      for (const auto& p : cap.photos)
        if (p.camera.name == view) f = &p;
      ASSERT_NE(f, nullptr);
      std::vector<uint8_t> img = f->rgb;
      for (int i = 0; i < dense.positions.rows(); ++i) {
        if (!observed[i]) continue;
        Eigen::Vector2d px;
        if (!f->camera.Project(dense.positions.row(i).transpose(), &px)) continue;
        int x = int(px.x()), y = int(px.y());
        if (x < 0 || y < 0 || x >= f->width || y >= f->height) continue;
        if (dense.normals.row(i).dot(f->camera.Center() - dense.positions.row(i).transpose()) <= 0) continue;
        uint8_t* q = &img[3 * (size_t(y) * f->width + x)];
        q[0] = covered[i] ? 0 : 255;
        q[1] = covered[i] ? 200 : 0;
        q[2] = 0;
      }
      auto png = EncodePngRgb8(img, f->width, f->height);
      ASSERT_TRUE(png.ok());
      std::ofstream(ws / fmt::format("coverage_{}.png", view)) << *png;
    }
    nlohmann::json j = e->ToJson();
    j["footprint_mm"] = cap.footprint_mm;
    j["mvs"] = rep->ToJson();
    std::ofstream(ws / "scan_error.json") << j.dump(2);
    EXPECT_LE(e->accuracy_median_mm, 0.5 * cap.footprint_mm);
    EXPECT_LE(e->accuracy_p90_mm, 2.0 * cap.footprint_mm);
    EXPECT_GE(e->completeness_fraction, 0.95);
  }
}

}  // namespace
}  // namespace facerig::recon
