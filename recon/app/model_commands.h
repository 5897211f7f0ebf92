// recon's rigging and bilinear-model commands (recon/rig, recon/bilinear), callable from the binary
// and from tests, like commands.h.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "recon/app/commands.h"
#include "recon/bilinear/bilinear_fit.h"
#include "recon/bilinear/bilinear_model.h"
#include "recon/rig/example_rig.h"

namespace facerig::recon {

// A subject's 52 blendshapes from a `recon session --out` folder's TU meshes (<expr>/tu.obj).
struct RigArgs {
  CommonArgs common;
  std::filesystem::path session_out;  // holds session.json (its subject) and <expression>/tu.obj
  std::string subject;                // default: session.json's subject
  bool allow_missing = false;         // rig from the expressions there when some of the 20 are missing
  RigOptions rig;
  bool write_obj = true;      // <out folder>/shapes/<ee>_<name>.obj, with the template's UVs
  std::filesystem::path out;  // rig file; default <session_out>/rig/rig.frrig (+ rig.json beside)
};
// The rig file written (RigArgs::out or its default).
Result<std::filesystem::path> RunRig(const RigArgs& args);

enum class ModelAction { kUpdate, kRebuild, kInfo, kFit };
struct ModelArgs {
  ModelAction action = ModelAction::kInfo;
  CommonArgs common;
  std::filesystem::path model_dir;          // versions + models.sqlite (model_store.h)
  std::vector<std::filesystem::path> rigs;  // update: the new subjects; rebuild: all (empty = current's)
  ModelOptions model;
  std::filesystem::path tu;  // fit: a TU mesh (template topology)
  FitOptions fit;
  std::filesystem::path out;  // fit: report JSON (and <stem>.obj, the fitted mesh)
};
Status RunModel(const ModelArgs& args);
// What `recon model info` prints: each version's registry row, plus its file's colour part
// (colour_subjects, colour_rank; file_error when the file cannot be read).
Result<nlohmann::json> ModelInfo(const std::filesystem::path& model_dir);

// A subject's rig into the model folder's next version: an update, or, when its subject is in the
// current version already (a session reconstructed again), a rebuild with its rig replaced.
Status AddToModel(const std::filesystem::path& model_dir, const std::filesystem::path& rig, int identity_rank,
                  int threads);

// The current model as FaceScape's .npz (recon/export/facescape_export.h) and, for each session
// given, its TU meshes in FaceScape's layout under the subject's model index.
struct ExportArgs {
  CommonArgs common;
  std::filesystem::path model_dir;
  std::vector<std::filesystem::path> session_outs;  // `recon session --out` folders (optional)
  bool with_personal = false;                       // gender and age in the info list (needs db)
  bool with_photos = false;                         // the multi-view layout (photos of faces; needs db)
  std::filesystem::path db;                         // rigd database for those fields
  std::filesystem::path out;                        // folder: facescape_bm.npz, facescape_bm_info.json, <index>/...
};
Status RunExport(const ExportArgs& args);

}  // namespace facerig::recon
