// Synthetic scans with exact ground truth for recon's tests and benchmarks: a seeded hw_sim subject in
// one expression, its dense detailed skin as the "raw scan", the ICT-topology base mesh (the TU mesh a
// perfect registration would produce) and the true landmarks and detail. Only tests and benchmarks link
// this library; the recon binary does not (tests/truth_boundary_test.sh).
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "hw_sim/face/albedo.h"
#include "hw_sim/face/dense_mesh.h"
#include "hw_sim/face/detail.h"
#include "hw_sim/face/skin.h"
#include "hw_sim/face/subject.h"
#include "recon/mesh/mesh.h"
#include "recon/template/template.h"

namespace facerig::recon::testing {

struct SimScan {
  std::string expression;
  Mesh scan;                    // dense displaced skin, mm (no UVs)
  Eigen::MatrixXd base_mm;      // #11248 by 3: true TU positions (template topology)
  Eigen::MatrixXd landmarks_mm; // #68 by 3 on the dense surface
  sim::DenseMesh dense;         // per scan vertex: base, displacement_mm, vertex_uv
  std::map<std::string, double> weights;  // the blendshape weights performed (truth, not the nominal ones)
};

// The ICT model (identities and blendshapes) and the 20 expressions, loaded once per process.
struct SimWorldData {
  IctModel model;
  std::vector<sim::ExpressionDef> expressions;
};
const SimWorldData& World();

// The trained 2D landmark model for tests and benchmarks: FACERIG_LANDMARK_MODEL if set, else the one
// the ctest fixture landmark_model trains into <build>/landmark_model/model.dat.
std::filesystem::path LandmarkModelPath();

// The registration template (recon/template, default options), loaded once per process; throws if the
// ICT FaceKit is missing.
const Template& SharedTemplate();

// `expression` is "neutral" or a name in config/expressions.json; `levels` of subdivision (2 ~ 0.18 M
// vertices, 3 ~ 0.7 M, 4 ~ 2.9 M). The subject is hw_sim's realistic one (out-of-model shape, the
// take's own performance and head pose) unless `realism` says otherwise (sim::RealismOptions::InSpan()
// for tests of fitting machinery on faces inside the template's model).
SimScan MakeSimScan(uint64_t seed, const std::string& expression, int levels, uint64_t take = 0,
                    const sim::RealismOptions& realism = {});

// The subject's own blendshapes (hw_sim truth): the base mesh (#11248 by 3 mm, unposed) of subject
// `seed` performing exactly `ict_weights` (ICT blendshape name -> weight; empty = its neutral), with
// the subject's soft tissue but no per-take noise, asymmetry, correctives or pose, at `levels` of
// subdivision (what MakeSimScan's base_mm is measured on).
Eigen::MatrixXd SubjectShapeMm(uint64_t seed, const std::map<std::string, double>& ict_weights, int levels,
                               const sim::RealismOptions& realism = {});

// Subject `seed`'s true skin albedo (hw_sim/face/albedo.h) sRGB-encoded to 0-255, RGB: what a perfect
// texture stage would give under white, even light.
class TrueAlbedo {
 public:
  explicit TrueAlbedo(uint64_t seed);
  // At (u, v), seen with a footprint of `footprint_mm` (pores fade below two samples across).
  Eigen::Vector3d Srgb(double u, double v, double footprint_mm) const;
  // A size by size texture map in the template's UV layout: texel (x, y) at u = (x + 0.5) / size,
  // v = 1 - (y + 0.5) / size (row 0 = top), rounded to 8 bits; size^2 * 3.
  std::vector<uint8_t> Texture(int size, double footprint_mm) const;
  double mm_per_uv() const { return detail_.mm_per_uv(); }  // skin millimetres per unit of UV

 private:
  sim::Subject subject_;
  sim::DetailField detail_;
  sim::AlbedoField albedo_;
};

}  // namespace facerig::recon::testing
