// FaceScape-format exports, so that code written for the FaceScape dataset reads facerig's output
// unchanged.
//
// Bilinear model (.npz, numpy): every key the FaceScape toolkit's `facescape_bm` loader reads:
//   shape_bm_core    f4 [3V, 52, K]  absolute shapes, [3v + c, expression e, identity k] (the loader
//                                    turns it into its residual form itself); mm
//   color_bm_core    f4 [3V, Kc], color_bm_mean f4 [3V]: the colour model (colour_model.h), 0-255
//                                    sRGB in the loader's BGR order (element 3v + c, c = b, g, r;
//                                    its gen_face_color divides by 255 and swaps to RGB); without
//                                    colours 0 components and a mid-grey mean
//   fv_indices, ft_indices           i4 [F, 3], 1-based (OBJ convention, as the toolkit writes them)
//   texcoords                        f4 [#UV, 2]
//   v_indices_front                  i4 [Vf], 0-based: the face region (template kNarrowFace + kFace)
//   fv_indices_front, ft_indices_front  i4 [Ff, 3], 1-based into the front vertices / texcoords
//   vc_dict_front                    i4 [Vf], 0-based vertex ids for the front's colours
//   vert_num, face_num, frontal_vert_num, frontal_face_num   0-d i4
//   facial_mask                      u1 [S, S] UV mask of the face region (255 inside)
//   sym_dict                         i4 [V], each vertex's mirror (x -> -x) on the template neutral
//   lm_list_v16                      i4 [68], landmark vertices (Multi-PIE order)
//   vert_10to16_dict, vert_16to10_dict  i4 [V], identity maps (one topology version here)
//   id_mean, id_var                  f4 [K]
// plus facerig's own keys (ignored by the loader): id_weights f8 [N, K] (each subject's u_n),
// color_weights f8 [Nc, Kc] and color_subjects i4 [Nc] (the colour subjects' coefficients and their
// 0-based identity indices: colours = color_bm_mean + color_bm_core.dot(color_weights[j])),
// exp_names (52 names as one '\n'-joined u1 array), model_version.
// The loader's formula then reproduces subject n's expression e:
//   verts = core_res.dot(id_weights[n]).dot(x).reshape(-1, 3),  x = [1, 0, ..., 1 at e, ...].
// Info list (<stem>_info.json): per identity its index (1-based, identity order), subject code and
// a valid flag; gender and age only with `with_personal` (from the rigd database).
//
// Multi-view layout (FaceScape's multi-view data): <out>/<index>/<k>_<exp>/<view>.jpg, the capture's
// photos byte for byte, named by each camera's index in the params.json the session used, which is
// copied beside them (FaceScape's convention: <view>_K, _Rt, _distortion, _width, _height, _valid,
// _sn, with _valid true only for the views with a photo here).
//
// TU layout: <out>/<index>/models_reg/<k>_<exp>.obj (+ .mtl naming its texture), the texture
// <k>_<exp>.png beside it, and <out>/<index>/dpmap/<k>_<exp>.png (k the 1-based protocol index),
// from a `recon session --out` folder.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "recon/bilinear/bilinear_model.h"
#include "recon/template/template.h"

namespace facerig::recon {

struct SubjectRecord {
  std::string code;
  std::optional<int> age;  // personal: exported only with with_personal
  std::string gender;      // personal: exported only with with_personal
};

struct NpzExportOptions {
  bool with_personal = false;  // gender and age in the info list
  int uv_mask_size = 1024;     // facial_mask texels per side
  int model_version = 0;       // recorded
  Status Check() const;
};

// Writes `npz` and <npz stem>_info.json. `subjects`: records for the model's subjects (by code;
// missing ones get code only).
Status ExportBilinearNpz(const BilinearModel& model, const Template& tmpl, const std::vector<SubjectRecord>& subjects,
                         const std::filesystem::path& npz, const NpzExportOptions& options = {});

// One capture of a subject for the multi-view layout.
struct MultiViewTake {
  std::string expression;                  // protocol name; its 1-based protocol index is k
  std::filesystem::path params;            // the cameras the session reconstructed it with
  std::vector<std::pair<std::string, std::filesystem::path>> photos;  // (body serial, JPEG)
};

// Writes the takes of identity `index`; returns the number of photos written. A photo whose serial
// no camera of its params.json has is an error naming both.
Result<int> ExportMultiView(const std::vector<MultiViewTake>& takes, int index, const std::filesystem::path& out);

// One subject's TU meshes, textures and displacement maps in FaceScape's layout, as identity `index`.
// Returns the number of expressions exported.
Result<int> ExportTuLayout(const std::filesystem::path& session_out, int index, const std::filesystem::path& out);

}  // namespace facerig::recon
