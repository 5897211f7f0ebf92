// The registration template: the skin surface of the ICT FaceKit head (face + head and neck, ICT
// vertices 0..11247, so template vertex i is ICT vertex i) in millimetres, with its UVs, the 68
// landmarks (Multi-PIE order) and region masks. Every TU mesh recon writes has this topology.
//
// Expressions of the template: X_e = 10 * (neutral + sum_j w_j * blend_j) (mm), the generic face
// posed with the hw_sim expression definitions (config/expressions.json) at intensity 1; they drive
// deformation transfer onto a subject's neutral TU mesh. The identity modes (PCA of ICT's scans) give
// the shape prior that starts registration (model_fit.h).
#pragma once

#include <Eigen/Core>

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/ict/ict_model.h"
#include "recon/mesh/mesh.h"

namespace facerig::recon {

enum class Region : unsigned char {
  kNarrowFace,  // ICT 0..6705: eyes, nose, mouth, cheeks (the part datasets evaluate)
  kFace,        // ICT 6706..9408: the rest of the face (forehead edge, jaw, ears' front)
  kHeadNeck,    // ICT 9409..11247: scalp, back of the head, neck
};

struct TemplateOptions {
  std::filesystem::path ict_dir;  // the ict-facekit folder; empty = DefaultIctDir()
  bool expressions = true;        // load the 53 blendshapes (needed for deformation transfer)
  int identities = 100;           // identity modes to load (0..100) for the shape-model fit
  Status Check() const;
};

struct Template {
  Mesh mesh;                       // #V by 3 mm (V = 11,248), #F by 3, UVs with seams
  std::vector<int> landmarks;      // 68 vertex ids
  std::vector<Region> region;      // per vertex
  std::vector<double> face_distance_mm;   // per vertex: distance to the nearest face-region vertex (0 on the face)
  std::vector<int> face_vertices;         // the vertices with InFace, ascending
  std::shared_ptr<const IctModel> model;  // the loaded model (identity modes, blendshapes)

  int num_vertices() const { return static_cast<int>(mesh.V.rows()); }
  bool InFace(int v) const { return region[v] != Region::kHeadNeck; }
  // The template posed with blendshape weights (name -> [0, 1]), #V by 3 mm. Unknown names are errors.
  Result<Eigen::MatrixXd> Posed(const std::map<std::string, double>& weights) const;
  // Identity mode k restricted to the skin, #V by 3 mm.
  Eigen::MatrixXd IdentityMode(int k) const;
  int num_identities() const { return static_cast<int>(model->identity.size()); }
  // Positions of the landmarks of `V` (#V by 3), #68 by 3.
  Eigen::MatrixXd LandmarkPositions(const Eigen::MatrixXd& V) const;
};

Result<Template> LoadTemplate(const TemplateOptions& options = {});

}  // namespace facerig::recon
