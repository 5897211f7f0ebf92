#include "recon/bilinear/model_store.h"

#include <fmt/format.h>

#include "common/base/log.h"
#include "common/base/time.h"
#include "common/db/sqlite.h"
#include "common/fs/array_file.h"
#include "common/fs/atomic_file.h"

namespace facerig::recon {

namespace fs = std::filesystem;

namespace {
auto Log() { return Logger("recon.model"); }
}  // namespace

namespace {
const std::vector<Migration> kMigrations = {{1, R"(
CREATE TABLE versions(
  version INTEGER PRIMARY KEY,
  file TEXT NOT NULL,
  created TEXT NOT NULL,
  kind TEXT NOT NULL CHECK (kind IN ('update', 'rebuild')),
  identity_rank INTEGER NOT NULL,
  subjects INTEGER NOT NULL,
  explained REAL NOT NULL,
  seconds REAL NOT NULL,
  sha256 TEXT NOT NULL);
CREATE TABLE version_subjects(
  version INTEGER NOT NULL REFERENCES versions(version),
  position INTEGER NOT NULL,
  subject TEXT NOT NULL,
  rig TEXT NOT NULL,
  rig_sha256 TEXT NOT NULL,
  PRIMARY KEY (version, position),
  UNIQUE (version, subject));
)"}};
}  // namespace

struct ModelStore::Impl {
  fs::path dir;
  Database db;
};

ModelStore::ModelStore() = default;
ModelStore::ModelStore(ModelStore&&) noexcept = default;
ModelStore& ModelStore::operator=(ModelStore&&) noexcept = default;
ModelStore::~ModelStore() = default;

Result<ModelStore> ModelStore::Open(const fs::path& dir) {
  if (Status s = MakeDirsDurable(dir); !s.ok()) return s.error().WithContext("model folder (--model-dir)");
  FR_ASSIGN_OR_RETURN(auto db, Database::Open(dir / "models.sqlite"));
  FR_RETURN_IF_ERROR(db.Migrate(kMigrations));
  ModelStore st;
  st.impl_ = std::unique_ptr<Impl>(new Impl{dir, std::move(db)});
  return st;
}

Result<std::vector<ModelVersion>> ModelStore::Versions() { return Query(false); }

Result<std::vector<ModelVersion>> ModelStore::Query(bool newest_only) {
  std::vector<ModelVersion> out;
  auto q = impl_->db.Prepare(
      newest_only
          ? "SELECT version, file, created, kind, identity_rank, explained, seconds, sha256 FROM versions ORDER BY "
            "version DESC LIMIT 1"
          : "SELECT version, file, created, kind, identity_rank, explained, seconds, sha256 FROM versions ORDER BY "
            "version");
  if (!q.ok()) return q.error();
  while (true) {
    FR_ASSIGN_OR_RETURN(auto row, q->Step());
    if (!row) break;
    ModelVersion v;
    v.version = static_cast<int>(q->ColumnInt(0));
    v.file = impl_->dir / q->ColumnText(1);
    v.created = q->ColumnText(2);
    v.kind = q->ColumnText(3);
    v.identity_rank = static_cast<int>(q->ColumnInt(4));
    v.explained = q->ColumnDouble(5);
    v.seconds = q->ColumnDouble(6);
    v.sha256 = q->ColumnText(7);
    out.push_back(std::move(v));
  }
  auto s =
      impl_->db.Prepare("SELECT subject, rig, rig_sha256 FROM version_subjects WHERE version = ?1 ORDER BY position");
  if (!s.ok()) return s.error();
  for (auto& v : out) {
    s->Reset();
    s->Bind(1, v.version);
    while (true) {
      FR_ASSIGN_OR_RETURN(auto row, s->Step());
      if (!row) break;
      v.subjects.push_back(s->ColumnText(0));
      v.rigs.push_back(s->ColumnText(1));
      v.rig_sha256.push_back(s->ColumnText(2));
    }
  }
  return out;
}

Result<std::optional<ModelVersion>> ModelStore::Current() {
  FR_ASSIGN_OR_RETURN(auto all, Query(true));  // the newest row and its subjects only
  if (all.empty()) return std::optional<ModelVersion>();
  return std::optional<ModelVersion>(all.back());
}

Result<BilinearModel> ModelStore::Load(const ModelVersion& v) {
  auto m = ReadModelFile(v.file);
  if (!m.ok()) return m.error().WithContext(fmt::format("model version {}", v.version));
  if (m->subjects != v.subjects) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: its subjects differ from the registry's", v.file.string()));
  }
  return m;
}

Result<ModelVersion> ModelStore::Commit(const BilinearModel& m, const ShapeSource& src,
                                        const std::vector<fs::path>& rigs, const std::string& kind, double seconds) {
  FR_ASSIGN_OR_RETURN(auto cur, Current());
  const int version = cur ? cur->version + 1 : 1;
  const std::string name = fmt::format("v{:04d}.frbm", version);
  const fs::path file = impl_->dir / name;
  if (Status s = WriteModelFile(file, m); !s.ok()) return s.error();  // before the rows: never a row without a file
  FR_ASSIGN_OR_RETURN(auto reader, ArrayFileReader::Open(file));
  Transaction tx(impl_->db);
  if (!tx.begun().ok()) return tx.begun().error();
  FR_ASSIGN_OR_RETURN(
      auto ins,
      impl_->db.Prepare(
          "INSERT INTO versions(version, file, created, kind, identity_rank, subjects, explained, seconds, sha256) "
          "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)"));
  ins.Bind(1, version).Bind(2, name).Bind(3, WallNowIso8601()).Bind(4, kind).Bind(5, m.rank());
  ins.Bind(6, static_cast<int>(m.subjects.size()))
      .Bind(7, m.Explained())
      .Bind(8, seconds)
      .Bind(9, reader.payload_sha256());
  FR_RETURN_IF_ERROR(ins.Run());
  FR_ASSIGN_OR_RETURN(
      auto sub,
      impl_->db.Prepare(
          "INSERT INTO version_subjects(version, position, subject, rig, rig_sha256) VALUES (?1, ?2, ?3, ?4, ?5)"));
  for (int n = 0; n < src.subjects(); ++n) {
    sub.Reset();
    sub.Bind(1, version)
        .Bind(2, n)
        .Bind(3, src.SubjectId(n))
        .Bind(4, fs::absolute(rigs[n]).string())
        .Bind(5, src.Fingerprint(n));
    FR_RETURN_IF_ERROR(sub.Run());
  }
  FR_RETURN_IF_ERROR(tx.Commit());
  FR_ASSIGN_OR_RETURN(auto now, Current());
  Log()->info("version {} ({}) with {} subjects, identity rank {}, {:.1f} % of the variance, {:.1f} s -> {}", version,
              kind, m.subjects.size(), m.rank(), 100 * m.Explained(), seconds, file.string());
  if (m.colour.empty()) {
    Log()->info("no colour part: none of the rigs carries skin colours (a neutral texture map)");
  } else {
    Log()->info("colour part: {} of {} subjects, {} components{}", m.colour.subjects.size(), m.subjects.size(),
                m.colour.rank(),
                m.colour.vertices_unseen ? fmt::format(", {} vertices no texture had", m.colour.vertices_unseen)
                                         : std::string());
  }
  return *now;
}

Result<ModelVersion> ModelStore::Update(const std::vector<fs::path>& rigs, const ModelOptions& o,
                                        const ModelProgress& progress) {
  if (rigs.empty()) return MakeError(ErrorCode::kInvalidArgument, "model update: give at least one --rig");
  Stopwatch sw;
  FR_ASSIGN_OR_RETURN(auto cur, Current());
  if (!cur) return BuildFrom(rigs, o, progress, "update");  // the first version
  FR_ASSIGN_OR_RETURN(auto model, Load(*cur));
  std::vector<fs::path> all = cur->rigs;
  all.insert(all.end(), rigs.begin(), rigs.end());
  FR_ASSIGN_OR_RETURN(auto src, RigFileSource(all));
  for (size_t n = 0; n < cur->rigs.size(); ++n) {
    if (src->Fingerprint(static_cast<int>(n)) != cur->rig_sha256[n]) {
      return MakeError(ErrorCode::kFailedPrecondition,
                       fmt::format("model update: the rig of {} ({}) changed since version {}; run `recon model "
                                   "rebuild` to take the new rig",
                                   cur->subjects[n], cur->rigs[n].string(), cur->version));
    }
  }
  FR_ASSIGN_OR_RETURN(auto m, UpdateModel(model, *src, o, progress));
  return Commit(m, *src, all, "update", sw.s());
}

Result<ModelVersion> ModelStore::Rebuild(const std::vector<fs::path>& rigs_in, const ModelOptions& o,
                                         const ModelProgress& progress) {
  std::vector<fs::path> rigs = rigs_in;
  if (rigs.empty()) {
    FR_ASSIGN_OR_RETURN(auto cur, Current());
    if (!cur)
      return MakeError(ErrorCode::kFailedPrecondition, "model rebuild: no model yet; give the subjects' --rig files");
    rigs = cur->rigs;
  }
  return BuildFrom(rigs, o, progress, "rebuild");
}

Result<ModelVersion> ModelStore::BuildFrom(const std::vector<fs::path>& rigs, const ModelOptions& o,
                                           const ModelProgress& progress, const std::string& kind) {
  Stopwatch sw;
  FR_ASSIGN_OR_RETURN(auto src, RigFileSource(rigs));
  FR_ASSIGN_OR_RETURN(auto m, BuildModel(*src, o, progress));
  return Commit(m, *src, rigs, kind, sw.s());
}

}  // namespace facerig::recon
