// The ICT FaceKit head model (../shared/ict-facekit, MIT; its LICENSE travels with derived data), read
// by hw_sim (synthetic subjects) and recon (the registration template): topology with UVs, 100 identity modes, 53 ARKit-style expression blendshapes, 68 landmarks.
//
// Shapes: positions are #V by 3 (V = 26,719), in centimetres as stored (+y up, +z out of the face);
// callers convert to millimetres (kMmPerCm). Modes and blendshapes are stored as deltas against the
// generic neutral. Triangles are #F by 3 vertex ids (quads split along their 0-2 diagonal) with the
// same-shaped UV ids.
#pragma once

#include <Eigen/Core>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "common/base/result.h"

namespace facerig {

constexpr double kMmPerCm = 10.0;

// Vertex ranges (inclusive) from the model's README.
struct IctRegions {
  static constexpr int kFaceEnd = 9408;        // face: 0..9408
  static constexpr int kSkinEnd = 11247;       // face + head and neck: 0..11247 (what cameras see)
  static constexpr int kMouthSocketEnd = 13293;
  static constexpr int kEyeballLeftBegin = 21451;
  static constexpr int kEyeballRightEnd = 24590;
};

enum class IctPart { kSkin, kMouthSocket, kEyeSocket, kGumsTongue, kTeeth, kEyeball, kOther };
IctPart PartOfVertex(int v);

struct IctModel {
  Eigen::MatrixXd neutral;                     // #V by 3, cm
  std::vector<Eigen::MatrixXf> identity;       // 100 deltas, each #V by 3, cm
  std::vector<std::string> expression_names;   // 53, model order
  std::map<std::string, Eigen::MatrixXf> expression;  // name -> delta, #V by 3, cm
  Eigen::MatrixXi triangles;                   // #F by 3 vertex ids
  Eigen::MatrixXi triangle_uvs;                // #F by 3 ids into uvs
  Eigen::MatrixXd uvs;                         // #UV by 2, in [0, 1]
  std::vector<int> landmarks;                  // 68 vertex ids, Multi-PIE order

  int num_vertices() const { return static_cast<int>(neutral.rows()); }
  // Triangles whose three vertices are all in [first, last].
  std::vector<int> TrianglesInRange(int first, int last) const;
  // One UV per vertex: that of the vertex's first triangle corner (#V by 2; (0, 0) if unused).
  Eigen::MatrixXd VertexUvs() const;
};

struct IctLoadOptions {
  int identities = 100;       // how many identity modes to load (0..100)
  bool expressions = true;    // load the 53 blendshapes
};

// Loads from `dir` (the ict-facekit folder holding FaceXModel/). Clear errors for missing or short files.
Result<IctModel> LoadIctModel(const std::filesystem::path& dir, const IctLoadOptions& options = {});

// The ict-facekit folder: FACERIG_ICT_DIR if set, else <source>/../shared/ict-facekit as configured
// at build time (FACERIG_SHARED_DIR).
std::filesystem::path DefaultIctDir();

}  // namespace facerig
