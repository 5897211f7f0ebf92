// Rasterisation of a mesh's UV layout: which triangle, and where in it, each texel centre falls.
// Texel (x, y) of a size by size map covers u in [x, x+1) / size and v in [1 - (y+1)/size, 1 - y/size)
// (row 0 is the top of the image, v = 1, as OBJ/OpenGL textures are stored). Texel centres are tested
// against each triangle's UV corners; a texel on no triangle is empty (tri = -1).
#pragma once

#include <Eigen/Core>

#include <vector>

#include "recon/mesh/mesh.h"

namespace facerig::recon {

struct UvRaster {
  int size = 0;
  std::vector<int> tri;                  // size*size, triangle id or -1; row-major from the top row
  std::vector<Eigen::Vector3f> bary;     // size*size, corner weights
  int covered = 0;                       // texels with a triangle

  int Index(int x, int y) const { return y * size + x; }
  // 3D position and interpolated vertex normal (unit) at texel i of mesh (V, F) with vertex normals N.
  // Any #V by 3 matrix type (a row-major copy is faster for per-texel loops: one cache line a vertex).
  template <typename Mat>
  Eigen::Vector3d Position(int i, const Mat& V, const Eigen::MatrixXi& F) const {
    const int f = tri[i];
    const Eigen::Vector3f& b = bary[i];
    const int a = F(f, 0), c = F(f, 1), e = F(f, 2);
    Eigen::Vector3d p;
    for (int k = 0; k < 3; ++k) p[k] = b[0] * V(a, k) + b[1] * V(c, k) + b[2] * V(e, k);
    return p;
  }
  template <typename Mat>
  Eigen::Vector3d Normal(int i, const Mat& N, const Eigen::MatrixXi& F) const {
    Eigen::Vector3d n = Position(i, N, F);
    const double l = n.norm();
    return l > 0 ? Eigen::Vector3d(n / l) : n;
  }
};

using RowMatrix3d = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

// Rasterises `mesh`'s UV triangles (mesh.has_uv() required) at size^2. `faces`, if non-empty, limits
// the triangles drawn. Parallel over rows.
UvRaster RasterizeUv(const Mesh& mesh, int size, const std::vector<char>& faces = {});

// Fills empty texels of `values` (size^2, with `valid` flags) that lie within `max_texels` of valid
// ones by repeated 3x3 averaging of valid neighbours (a texel is filled once some neighbour is valid);
// `mask` (size^2, or empty = everywhere) limits where filling may happen. Returns texels filled.
int FillFromNeighbours(int size, std::vector<float>* values, std::vector<char>* valid, const std::vector<char>& mask,
                       int max_texels, int channels = 1);

// Bilinear lookup of a size^2 single-channel map at (u, v) with the convention above.
double SampleBilinear(const std::vector<float>& map, int size, double u, double v);

}  // namespace facerig::recon
