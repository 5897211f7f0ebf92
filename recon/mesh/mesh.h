// Triangle meshes in recon, and their files.
//
// Shapes: V is #V by 3 positions in millimetres (always, after reading); F is #F by 3 vertex ids;
// optional per-corner texture coordinates: UV is #UV by 2, FUV is #F by 3 ids into UV (UV seams allowed).
// Files: PLY (ascii or binary) and OBJ (with vt) through OpenMesh; writes are atomic.
// Units: a scan in metres or centimetres is detected from its size (a head or face is 0.1-1 m across)
// or given explicitly, and the conversion is reported (ReadInfo) and logged.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <vector>

#include "common/base/result.h"

namespace facerig::recon {

struct Mesh {
  Eigen::MatrixXd V;    // #V by 3, mm
  Eigen::MatrixXi F;    // #F by 3
  Eigen::MatrixXd UV;   // #UV by 2 (empty if none)
  Eigen::MatrixXi FUV;  // #F by 3 (empty if none)
  bool has_uv() const { return UV.rows() > 0 && FUV.rows() == F.rows(); }
};

enum class LengthUnit { kAuto, kMillimetre, kCentimetre, kMetre };
const char* LengthUnitName(LengthUnit u);
// Millimetres per unit (1 for kAuto and kMillimetre).
double MillimetresPer(LengthUnit u);

struct ReadOptions {
  LengthUnit unit = LengthUnit::kAuto;  // the file's unit; kAuto guesses from the bounding box
  // Real scans are often non-manifold. By default such a file is repaired as it is read: a vertex whose
  // fans do not join is split, a face on an edge shared by 3+ faces is dropped (counted in ReadInfo and
  // logged). strict_manifold refuses the file instead.
  bool strict_manifold = false;
  // A vertex with a NaN or infinite coordinate is refused (an error naming it) unless this is set: then
  // it is dropped with its faces, counted in ReadInfo and logged (COLMAP's poisson_mesher writes the
  // odd one from a sparse region of the octree).
  bool drop_non_finite = false;
};

struct ReadInfo {
  LengthUnit unit = LengthUnit::kMillimetre;  // the unit the file was taken to be in
  double scale_to_mm = 1;
  int split_vertices = 0;                     // non-manifold vertices split (repair)
  int dropped_faces = 0;                      // non-manifold faces dropped (repair)
  int dropped_non_finite = 0;                 // vertices with a NaN or infinite coordinate dropped (drop_non_finite)
};

// Reads `path` (.ply or .obj). Errors: unreadable or unknown format, no faces, NaN/Inf coordinates,
// non-manifold input with strict_manifold, faces referencing missing vertices.
Result<Mesh> ReadMesh(const std::filesystem::path& path, const ReadOptions& options = {}, ReadInfo* info = nullptr);
// Writes .ply (binary) or .obj (with UVs if present), atomically.
Status WriteMesh(const std::filesystem::path& path, const Mesh& mesh);
// Structural checks shared by readers and algorithms (empty, NaN, index range, all-degenerate).
Status CheckMesh(const Mesh& mesh, const std::string& what);
// One UV per vertex (#V ids into mesh.UV): its first corner's, in face order; -1 for a vertex on no
// face. On a UV seam either side's UV names the same surface point. Needs has_uv().
std::vector<int> FirstCornerUvs(const Mesh& mesh);

// Bounding-box diagonal, in the mesh's units.
double BoxDiagonal(const Eigen::MatrixXd& V);
// The unit a head-sized object of this diagonal is most likely in.
LengthUnit GuessUnit(double diagonal);

}  // namespace facerig::recon
