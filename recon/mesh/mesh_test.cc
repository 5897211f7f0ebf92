#include "recon/mesh/mesh.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <filesystem>

#include "common/fs/atomic_file.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

fs::path Dir() {
  fs::path d = fs::path(FACERIG_BINARY_DIR) / "test-tmp/recon_mesh";
  fs::create_directories(d);
  return d;
}

// A UV sphere of radius r (a head-sized test object), with a UV per vertex.
Mesh Sphere(double r, int nu = 24, int nv = 12) {
  Mesh m;
  m.V.resize(nu * (nv + 1), 3);
  m.UV.resize(nu * (nv + 1), 2);
  for (int j = 0; j <= nv; ++j) {
    for (int i = 0; i < nu; ++i) {
      double th = M_PI * j / nv, ph = 2 * M_PI * i / nu;
      m.V.row(j * nu + i) << r * std::sin(th) * std::cos(ph), r * std::cos(th), r * std::sin(th) * std::sin(ph);
      m.UV.row(j * nu + i) << double(i) / nu, double(j) / nv;
    }
  }
  std::vector<Eigen::Vector3i> f;
  for (int j = 1; j < nv - 1; ++j) {  // skip the pole rows (degenerate), leaving two holes
    for (int i = 0; i < nu; ++i) {
      int a = j * nu + i, b = j * nu + (i + 1) % nu, c = (j + 1) * nu + i, d = (j + 1) * nu + (i + 1) % nu;
      f.push_back({a, c, b});
      f.push_back({b, c, d});
    }
  }
  m.F.resize(static_cast<int>(f.size()), 3);
  for (size_t k = 0; k < f.size(); ++k) m.F.row(static_cast<int>(k)) = f[k].transpose();
  m.FUV = m.F;
  return m;
}

TEST(Mesh, PlyAndObjRoundTripInMillimetres) {
  Mesh s = Sphere(120);
  ASSERT_TRUE(WriteMesh(Dir() / "s.ply", s).ok());
  ASSERT_TRUE(WriteMesh(Dir() / "s.obj", s).ok());
  for (const char* name : {"s.ply", "s.obj"}) {
    ReadInfo info;
    auto m = ReadMesh(Dir() / name, {}, &info);
    ASSERT_TRUE(m.ok()) << m.error().ToString();
    EXPECT_EQ(info.unit, LengthUnit::kMillimetre);
    ASSERT_EQ(m->V.rows(), s.V.rows());
    ASSERT_EQ(m->F.rows(), s.F.rows());
    EXPECT_LT((m->V - s.V).cwiseAbs().maxCoeff(), 1e-4) << name;
  }
  auto obj = ReadMesh(Dir() / "s.obj");
  ASSERT_TRUE(obj->has_uv());
  // Corner UVs survive: the UV of each face corner is that of its vertex.
  for (int f = 0; f < obj->F.rows(); f += 37) {
    for (int k = 0; k < 3; ++k) {
      EXPECT_LT((obj->UV.row(obj->FUV(f, k)) - s.UV.row(obj->F(f, k))).norm(), 1e-5);
    }
  }
}

TEST(Mesh, UnitsAreDetectedOrGiven) {
  Mesh metres = Sphere(0.12);
  ASSERT_TRUE(WriteMesh(Dir() / "m.ply", metres).ok());
  ReadInfo info;
  auto m = ReadMesh(Dir() / "m.ply", {}, &info);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(info.unit, LengthUnit::kMetre);
  EXPECT_NEAR(BoxDiagonal(m->V), BoxDiagonal(metres.V) * 1000, 1e-3);  // PLY stores floats
  Mesh cm = Sphere(12);
  ASSERT_TRUE(WriteMesh(Dir() / "cm.ply", cm).ok());
  EXPECT_NEAR(BoxDiagonal(ReadMesh(Dir() / "cm.ply")->V), BoxDiagonal(cm.V) * 10, 1e-3);
  // Given explicitly: a 12 cm sphere said to be in mm stays as it is.
  EXPECT_NEAR(BoxDiagonal(ReadMesh(Dir() / "cm.ply", {LengthUnit::kMillimetre})->V), BoxDiagonal(cm.V), 1e-4);
}

TEST(Mesh, BadInputGetsClearErrors) {
  EXPECT_EQ(ReadMesh(Dir() / "missing.ply").error().code, ErrorCode::kNotFound);
  ASSERT_TRUE(AtomicWriteFile(Dir() / "garbage.ply", "this is not a mesh").ok());
  EXPECT_FALSE(ReadMesh(Dir() / "garbage.ply").ok());
  ASSERT_TRUE(AtomicWriteFile(Dir() / "x.stl", "solid").ok());
  EXPECT_NE(ReadMesh(Dir() / "x.stl").error().message.find("unknown mesh format"), std::string::npos);
  ASSERT_TRUE(AtomicWriteFile(Dir() / "empty.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n").ok());
  EXPECT_NE(ReadMesh(Dir() / "empty.obj").error().message.find("empty mesh"), std::string::npos);
  ASSERT_TRUE(AtomicWriteFile(Dir() / "nan.obj", "v 0 0 0\nv nan 0 0\nv 0 100 0\nv 100 100 0\nf 1 2 3\nf 1 3 4\n").ok());
  auto nan = ReadMesh(Dir() / "nan.obj");
  ASSERT_FALSE(nan.ok());
  EXPECT_NE(nan.error().message.find("NaN"), std::string::npos) << nan.error().message;
  // With drop_non_finite (recon mvs, on COLMAP's Poisson output, a binary PLY) the vertex goes with
  // its face.
  {
    std::string ply =
        "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
        "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n";
    const float xyz[12] = {0, 0, 0, std::nanf(""), 0, 0, 0, 100, 0, 100, 100, 0};
    ply.append(reinterpret_cast<const char*>(xyz), sizeof(xyz));
    for (const std::array<int32_t, 3>& f : {std::array<int32_t, 3>{0, 1, 2}, std::array<int32_t, 3>{0, 2, 3}}) {
      ply.push_back(3);
      ply.append(reinterpret_cast<const char*>(f.data()), 12);
    }
    ASSERT_TRUE(AtomicWriteFile(Dir() / "nan_bin.ply", ply).ok());
  }
  EXPECT_NE(ReadMesh(Dir() / "nan_bin.ply").error().message.find("NaN"), std::string::npos);
  ReadOptions drop;
  drop.drop_non_finite = true;
  ReadInfo dinfo;
  auto dropped = ReadMesh(Dir() / "nan_bin.ply", drop, &dinfo);
  ASSERT_TRUE(dropped.ok()) << dropped.error().ToString();
  EXPECT_EQ(dinfo.dropped_non_finite, 1);
  ASSERT_EQ(dropped->V.rows(), 3);
  ASSERT_EQ(dropped->F.rows(), 1);
  EXPECT_TRUE(dropped->V.allFinite());
  EXPECT_EQ(dropped->V.row(dropped->F(0, 2)), Eigen::RowVector3d(100, 100, 0));
  // A binary PLY with a NaN coordinate is read and refused by the checks.
  Mesh bad = Sphere(100);
  bad.V(5, 1) = std::nan("");
  EXPECT_FALSE(WriteMesh(Dir() / "nan.ply", bad).ok());  // never written either
  // Three triangles on one edge: a complex (non-manifold) edge.
  ASSERT_TRUE(AtomicWriteFile(Dir() / "nm.obj", "v 0 0 0\nv 100 0 0\nv 0 100 0\nv 0 -100 0\nv 0 0 100\n"
                                                 "f 1 2 3\nf 2 1 4\nf 1 2 5\n").ok());
  // Repaired by default (real scans are often non-manifold), with the repair counted.
  ReadInfo info;
  auto kept = ReadMesh(Dir() / "nm.obj", {}, &info);
  ASSERT_TRUE(kept.ok()) << kept.error().ToString();
  EXPECT_EQ(kept->F.rows() + info.dropped_faces, 3);
  EXPECT_GT(info.dropped_faces + info.split_vertices, 0);
  // --strict-manifold refuses it, naming the option.
  ReadOptions strict;
  strict.strict_manifold = true;
  auto nm = ReadMesh(Dir() / "nm.obj", strict);
  ASSERT_FALSE(nm.ok());
  EXPECT_NE(nm.error().message.find("non-manifold"), std::string::npos) << nm.error().message;
  EXPECT_NE(nm.error().message.find("--strict-manifold"), std::string::npos) << nm.error().message;
}

}  // namespace
}  // namespace facerig::recon
