// Versioned bilinear models in one folder, and which subjects each version holds.
//
//   <dir>/v0001.frbm, v0002.frbm, ...   model files (bilinear_model.h), each written once, atomically
//   <dir>/models.sqlite                 the registry:
//     versions(version, file, created, kind 'update' | 'rebuild', identity_rank, subjects, explained,
//              seconds, sha256 of the model payload)
//     version_subjects(version, position, subject, rig path, rig sha256)   identity-mode order
// The current version is the newest. A version's file is complete on disk before its rows are
// committed, so a crash or a refused input (a subject twice, another topology, a damaged rig or model
// file) leaves the current version as it was. An update re-reads the current subjects' rigs and
// refuses one whose content changed since (its sha256), naming `recon model rebuild`.
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "recon/bilinear/bilinear_model.h"

namespace facerig::recon {

struct ModelVersion {
  int version = 0;
  std::filesystem::path file;
  std::string created, kind;
  int identity_rank = 0;
  double explained = 0, seconds = 0;
  std::string sha256;
  std::vector<std::string> subjects;
  std::vector<std::filesystem::path> rigs;
  std::vector<std::string> rig_sha256;
};

class ModelStore {
 public:
  static Result<ModelStore> Open(const std::filesystem::path& dir);
  ModelStore(ModelStore&&) noexcept;
  ModelStore& operator=(ModelStore&&) noexcept;
  ~ModelStore();

  Result<std::optional<ModelVersion>> Current();
  Result<std::vector<ModelVersion>> Versions();
  Result<BilinearModel> Load(const ModelVersion& v);
  // The current model plus these subjects' rigs (the first version when there is none).
  Result<ModelVersion> Update(const std::vector<std::filesystem::path>& rigs, const ModelOptions& options,
                              const ModelProgress& progress = {});
  // A new version from scratch from `rigs` (empty: the current version's rigs, re-read).
  Result<ModelVersion> Rebuild(const std::vector<std::filesystem::path>& rigs, const ModelOptions& options,
                               const ModelProgress& progress = {});

 private:
  ModelStore();
  // Every version, or only the newest, with their subjects.
  Result<std::vector<ModelVersion>> Query(bool newest_only);
  // A version from scratch from `rigs` ("update" for the first version, or "rebuild").
  Result<ModelVersion> BuildFrom(const std::vector<std::filesystem::path>& rigs, const ModelOptions& options,
                                 const ModelProgress& progress, const std::string& kind);
  Result<ModelVersion> Commit(const BilinearModel& m, const ShapeSource& src,
                              const std::vector<std::filesystem::path>& rigs, const std::string& kind, double seconds);
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace facerig::recon
