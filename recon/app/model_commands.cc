#include "recon/app/model_commands.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <set>

#include "common/base/log.h"
#include "common/fs/array_file.h"
#include "common/fs/atomic_file.h"
#include "common/protocol/expression_protocol.h"
#include "common/session/store.h"
#include "recon/bilinear/model_store.h"
#include "recon/export/facescape_export.h"
#include "recon/mesh/mesh.h"
#include "recon/rig/blendshapes.h"
#include "recon/rig/rig_io.h"
#include "recon/template/template.h"
#include "recon/texture/vertex_colour.h"

namespace facerig::recon {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
auto Log() { return Logger("recon"); }

// The template without identity modes; with its blendshapes when `expressions` (rigging needs them).
Result<Template> RigTemplate(const CommonArgs& c, bool expressions = true) {
  TemplateOptions to;
  to.ict_dir = c.ict_dir;
  to.identities = 0;
  to.expressions = expressions;
  return LoadTemplate(to);
}

// The current version of a model folder and its model; `what` names the command in errors.
struct CurrentModel {
  ModelVersion version;
  BilinearModel model;
};
Result<CurrentModel> LoadCurrent(ModelStore& store, const char* what) {
  FR_ASSIGN_OR_RETURN(auto cur, store.Current());
  if (!cur)
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("{}: no model version yet (`recon model update`)", what));
  FR_ASSIGN_OR_RETURN(auto model, store.Load(*cur));
  return CurrentModel{std::move(*cur), std::move(model)};
}
}  // namespace

Result<fs::path> RunRig(const RigArgs& a) {
  if (a.session_out.empty())
    return MakeError(ErrorCode::kInvalidArgument, "rig: give --session-out (a `recon session --out` folder)");
  auto sj_text = ReadFile(a.session_out / "session.json");
  if (!sj_text.ok())
    return sj_text.error().WithContext("rig: --session-out has no session.json (run `recon session` first)");
  json sj = json::parse(*sj_text, nullptr, false);
  if (sj.is_discarded() || !sj.is_object()) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: unreadable", (a.session_out / "session.json").string()));
  }
  const std::string subject = !a.subject.empty() ? a.subject : sj.value("subject", std::string());
  if (subject.empty()) return MakeError(ErrorCode::kInvalidArgument, "rig: no subject in session.json; give --subject");
  // The reconstructed expressions (no error in session.json, a tu.obj on disk), in protocol order.
  std::set<std::string> done;
  for (const auto& e : sj.value("expressions", json::array())) {
    if (!e.contains("error") && e.contains("expression")) done.insert(e["expression"].get<std::string>());
  }
  FR_ASSIGN_OR_RETURN(auto tmpl, RigTemplate(a.common));
  std::vector<RigExpression> in;
  std::vector<std::string> missing, others;
  for (const auto& name : FaceScapeProtocol()) {
    const fs::path tu = a.session_out / name / "tu.obj";
    if (!done.count(name) || !fs::exists(tu)) {
      missing.push_back(name);
      continue;
    }
    auto mesh = ReadMesh(tu, {LengthUnit::kMillimetre});
    if (!mesh.ok()) return mesh.error().WithContext("rig");
    if (mesh->V.rows() != tmpl.num_vertices()) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("rig: {} has {} vertices, the template {} (not a TU mesh of this template)",
                                   tu.string(), mesh->V.rows(), tmpl.num_vertices()));
    }
    in.push_back({name, mesh->V});
    if (name != "neutral") others.push_back(name);
  }
  if (std::find(missing.begin(), missing.end(), "neutral") != missing.end()) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("rig: {} has no neutral TU mesh", a.session_out.string()));
  }
  if (!missing.empty()) {
    std::string list;
    for (const auto& m : missing) list += (list.empty() ? "" : ", ") + m;
    if (!a.allow_missing) {
      return MakeError(ErrorCode::kFailedPrecondition,
                       fmt::format("rig: {} lacks {} of the 20 expressions ({}); reconstruct them, or rig from the {} "
                                   "there with --allow-missing",
                                   a.session_out.string(), missing.size(), list, in.size()));
    }
    Logger("recon.rig")->warn("{} expressions missing ({}), rigging from {}", missing.size(), list, in.size());
  }
  FR_ASSIGN_OR_RETURN(auto defs, LoadExpressions(ExpressionsFileOf(a.common), tmpl.model->expression_names));
  FR_ASSIGN_OR_RETURN(auto nominal, ProtocolRigWeights(defs, others));
  FR_ASSIGN_OR_RETURN(auto generic, MakeGenericRig(tmpl));
  RigOptions ro = a.rig;
  if (a.common.threads > 0) ro.threads = a.common.threads;
  Log()->info("rig {}: {} expressions, {} iterations", subject, in.size(), ro.iterations);
  FR_ASSIGN_OR_RETURN(auto rig, RigSubject(tmpl, generic, in, nominal, ro));
  if (ro.prior == RigPrior::kBest) {
    Log()->info(
        "rig {}: prior {} (generic shapes reproduce the captures within {:.3f} mm by transfer, {:.3f} as "
        "offsets; --prior forces one)",
        subject, RigPriorName(rig.prior), rig.prior_residual_transfer_mm, rig.prior_residual_additive_mm);
  }
  // The skin colour per vertex from the neutral's texture map (the model's colour part).
  const fs::path texture = a.session_out / "neutral" / "texture";
  int face_coloured = 0;
  if (fs::exists(texture.string() + ".png")) {
    auto colours = ReadVertexColours(tmpl.mesh, texture);
    if (!colours.ok()) return colours.error().WithContext("rig: the neutral's texture map");
    for (int v : tmpl.face_vertices) face_coloured += colours->valid[static_cast<size_t>(v)] != 0;
    rig.colour_rgb = std::move(colours->rgb);
    rig.colour_valid = std::move(colours->valid);
  } else {
    Logger("recon.rig")
        ->warn("no {}.png: the rig carries no skin colours (the model's colour part leaves {} out)", texture.string(),
               subject);
  }
  const fs::path out = a.out.empty() ? a.session_out / "rig" / "rig.frrig" : a.out;
  FR_RETURN_IF_ERROR(WriteRigFile(out, subject, rig, ro));
  json rows = json::array();
  double worst = 0;
  for (size_t j = 0; j < rig.expressions.size(); ++j) {
    json w = json::object();
    for (int i = 0; i < kRigExpressions; ++i) {
      if (rig.weights(static_cast<Eigen::Index>(j), i) >= 0.05)
        w[RigShapes()[i + 1].name] = rig.weights(static_cast<Eigen::Index>(j), i);
    }
    rows.push_back({{"expression", rig.expressions[j]},
                    {"residual_face_mean_mm", rig.residual_mm[j]},
                    {"residual_face_max_mm", rig.residual_max_mm[j]},
                    {"align_rms_mm", rig.align_rms_mm[j]},
                    {"weights", w}});
    worst = std::max(worst, rig.residual_mm[j]);
    Log()->info("  {:<14} residual face mean {:.3f} mm, max {:.2f} mm", rig.expressions[j], rig.residual_mm[j],
                rig.residual_max_mm[j]);
  }
  json report{{"subject", subject},
              {"rig", out.string()},
              {"expressions", rows},
              {"missing", missing},
              {"worst_residual_face_mean_mm", worst},
              {"seconds", rig.seconds},
              {"stable_vertices", rig.stable_vertices},
              {"prior",
               {{"used", RigPriorName(rig.prior)},
                {"asked", RigPriorName(ro.prior)},
                {"meaning",
                 "the generic shapes on the subject the blendshapes are regularised towards; with "
                 "'best', the one whose shapes (weights fitted) reproduce the captures better"},
                {"residual_transfer_mm",
                 std::isnan(rig.prior_residual_transfer_mm) ? json(nullptr) : json(rig.prior_residual_transfer_mm)},
                {"residual_additive_mm",
                 std::isnan(rig.prior_residual_additive_mm) ? json(nullptr) : json(rig.prior_residual_additive_mm)}}},
              {"colour_face_vertices", rig.colour_rgb.rows() ? json(face_coloured) : json(nullptr)}};
  if (Status s = AtomicWriteFile(out.parent_path() / (out.stem().string() + ".json"), report.dump(1)); !s.ok())
    return s.error();
  if (a.write_obj) {
    Mesh m = tmpl.mesh;
    for (int e = 0; e < kRigShapes; ++e) {
      m.V = rig.Shape(e);
      if (Status s = WriteMesh(out.parent_path() / "shapes" / fmt::format("{:02d}_{}.obj", e, RigShapes()[e].name), m);
          !s.ok()) {
        return s.error();
      }
    }
  }
  Log()->info("rig {}: 52 blendshapes in {:.1f} s, worst expression residual {:.3f} mm face mean{} -> {}", subject,
              rig.seconds, worst,
              rig.colour_rgb.rows()
                  ? fmt::format(", colours for {} of {} face vertices", face_coloured, tmpl.face_vertices.size())
                  : std::string(),
              out.string());
  return out;
}

namespace {
json VersionJson(const ModelVersion& v) {
  return {{"version", v.version},
          {"file", v.file.string()},
          {"created", v.created},
          {"kind", v.kind},
          {"identity_rank", v.identity_rank},
          {"subjects", v.subjects},
          {"explained", v.explained},
          {"seconds", v.seconds},
          {"sha256", v.sha256}};
}
}  // namespace

Result<json> ModelInfo(const fs::path& model_dir) {
  FR_ASSIGN_OR_RETURN(auto store, ModelStore::Open(model_dir));
  FR_ASSIGN_OR_RETURN(auto all, store.Versions());
  json j = json::array();
  for (const auto& v : all) {
    json row = VersionJson(v);
    // The colour part, from the model file's header (the registry does not record it).
    auto header = ArrayFileReader::Open(v.file);
    if (header.ok()) {
      row["colour_subjects"] = header->meta().value("colour_subjects", 0);
      row["colour_rank"] = header->meta().value("colour_rank", 0);
    } else {
      row["file_error"] = header.error().ToString();
    }
    j.push_back(std::move(row));
  }
  return j;
}

Status RunModel(const ModelArgs& a) {
  if (a.model_dir.empty()) return MakeError(ErrorCode::kInvalidArgument, "model: give --model-dir");
  FR_ASSIGN_OR_RETURN(auto store, ModelStore::Open(a.model_dir));
  ModelOptions mo = a.model;
  if (a.common.threads > 0) mo.threads = a.common.threads;
  int64_t last_pct = -1;
  auto progress = [&](const std::string& stage, int64_t done, int64_t total) {
    int64_t pct = 100 * done / std::max<int64_t>(1, total);
    if (pct / 25 != last_pct / 25 || done == total) Logger("recon.model")->info("{} {}%", stage, pct);
    last_pct = pct;
  };
  switch (a.action) {
    case ModelAction::kUpdate: {
      FR_ASSIGN_OR_RETURN(auto v, store.Update(a.rigs, mo, progress));
      return OkStatus();
    }
    case ModelAction::kRebuild: {
      FR_ASSIGN_OR_RETURN(auto v, store.Rebuild(a.rigs, mo, progress));
      return OkStatus();
    }
    case ModelAction::kInfo: {
      FR_ASSIGN_OR_RETURN(auto j, ModelInfo(a.model_dir));
      std::printf("%s\n", j.dump(1).c_str());
      if (j.empty())
        Logger("recon.model")->info("{} holds no version yet (`recon model update --rig ...`)", a.model_dir.string());
      return OkStatus();
    }
    case ModelAction::kFit: {
      if (a.tu.empty()) return MakeError(ErrorCode::kInvalidArgument, "model fit: give --tu (a TU mesh)");
      FR_ASSIGN_OR_RETURN(auto cm, LoadCurrent(store, "model fit"));
      const ModelVersion* cur = &cm.version;
      const BilinearModel* model = &cm.model;
      auto mesh = ReadMesh(a.tu, {LengthUnit::kMillimetre});
      if (!mesh.ok()) return mesh.error();
      FR_ASSIGN_OR_RETURN(auto tmpl, RigTemplate(a.common, false));
      FR_ASSIGN_OR_RETURN(auto fit, FitBilinear(*model, mesh->V, tmpl.face_vertices, a.fit));
      Logger("recon.model")
          ->info("fit: version {}, identity rank {}: face mean {:.3f} mm, rms {:.3f} mm", cur->version,
                 fit.identity.size(), fit.mean_mm, fit.rms_mm);
      if (!a.out.empty()) {
        json w = json::object();
        for (int e = 1; e < kModelExpressions; ++e) {
          if (fit.expression[e] >= 0.05) w[RigShapes()[e].name] = fit.expression[e];
        }
        json j{{"model_version", cur->version},
               {"tu", a.tu.string()},
               {"identity_rank", fit.identity.size()},
               {"face_mean_mm", fit.mean_mm},
               {"face_rms_mm", fit.rms_mm},
               {"identity", std::vector<double>(fit.identity.data(), fit.identity.data() + fit.identity.size())},
               {"expression_weights", w}};
        FR_RETURN_IF_ERROR(AtomicWriteFile(a.out, j.dump(1)));
        Mesh m = tmpl.mesh;
        m.V = fit.fitted;
        FR_RETURN_IF_ERROR(WriteMesh(a.out.parent_path() / (a.out.stem().string() + ".obj"), m));
      }
      return OkStatus();
    }
  }
  return OkStatus();
}

Status AddToModel(const fs::path& model_dir, const fs::path& rig, int identity_rank, int threads) {
  FR_ASSIGN_OR_RETURN(auto store, ModelStore::Open(model_dir));
  auto info = ReadRigFile(rig, nullptr);
  if (!info.ok()) return info.error();
  ModelOptions mo;
  mo.identity_rank = identity_rank;
  mo.threads = threads;
  FR_ASSIGN_OR_RETURN(auto cur, store.Current());
  if (cur) {
    auto& v = *cur;
    auto it = std::find(v.subjects.begin(), v.subjects.end(), info->subject);
    if (it != v.subjects.end()) {
      std::vector<fs::path> rigs = v.rigs;
      rigs[static_cast<size_t>(it - v.subjects.begin())] = rig;
      Logger("recon.model")->info("{} is in version {} already: rebuilding with its new rig", info->subject, v.version);
      auto r = store.Rebuild(rigs, mo);
      return r.ok() ? OkStatus() : Status(r.error());
    }
  }
  auto u = store.Update({rig}, mo);
  return u.ok() ? OkStatus() : Status(u.error());
}

Status RunExport(const ExportArgs& a) {
  if (a.model_dir.empty() || a.out.empty())
    return MakeError(ErrorCode::kInvalidArgument, "export: give --model-dir and --out");
  if ((a.with_personal || a.with_photos) && a.db.empty()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("export: {} needs --db (the rigd database holding them)",
                                 a.with_personal ? "--with-personal" : "--with-photos"));
  }
  if (a.with_photos && a.session_outs.empty()) {
    return MakeError(ErrorCode::kInvalidArgument, "export: --with-photos exports the photos of --session-out folders: give one");
  }
  FR_ASSIGN_OR_RETURN(auto store, ModelStore::Open(a.model_dir));
  FR_ASSIGN_OR_RETURN(auto cm, LoadCurrent(store, "export"));
  const ModelVersion* cur = &cm.version;
  const BilinearModel* model = &cm.model;
  FR_ASSIGN_OR_RETURN(auto tmpl, RigTemplate(a.common, false));
  std::vector<SubjectRecord> records;
  if (a.with_personal) {
    FR_ASSIGN_OR_RETURN(auto db, session::Store::OpenReadOnly(a.db));
    for (const auto& code : model->subjects) {
      auto s = db->FindSubject(code);
      if (s.ok()) records.push_back({code, s->age, s->gender});
    }
  }
  NpzExportOptions no;
  no.with_personal = a.with_personal;
  no.model_version = cur->version;
  FR_RETURN_IF_ERROR(ExportBilinearNpz(*model, tmpl, records, a.out / "facescape_bm.npz", no));
  Logger("recon.export")
      ->info("model version {} ({} identities, rank {}) -> {}", cur->version, model->subjects.size(), model->rank(),
             (a.out / "facescape_bm.npz").string());
  for (const auto& so : a.session_outs) {
    auto sj = ReadFile(so / "session.json");
    if (!sj.ok()) return sj.error().WithContext("export: --session-out");
    json j = json::parse(*sj, nullptr, false);
    const std::string subject = j.is_object() ? j.value("subject", std::string()) : std::string();
    auto it = std::find(model->subjects.begin(), model->subjects.end(), subject);
    if (it == model->subjects.end()) {
      return MakeError(ErrorCode::kNotFound,
                       fmt::format("export: subject '{}' of {} is not in model version {} (`recon rig`, then `recon "
                                   "model update`)",
                                   subject, so.string(), cur->version));
    }
    const int index = static_cast<int>(it - model->subjects.begin()) + 1;
    FR_ASSIGN_OR_RETURN(auto n, ExportTuLayout(so, index, a.out));
    Logger("recon.export")->info("{} as identity {}: {} expressions", subject, index, n);
    if (a.with_photos) {
      FR_ASSIGN_OR_RETURN(auto db, session::Store::OpenReadOnly(a.db));
      std::vector<MultiViewTake> takes;
      for (const auto& e : j.value("expressions", json::array())) {
        if (!e.contains("params") || !e.contains("capture")) continue;  // failed, or a session before params were recorded
        MultiViewTake t{e.value("expression", std::string()), e.value("params", std::string()), {}};
        auto images = db->ImagesOf(e["capture"].get<int64_t>());
        if (!images.ok()) return images.error().WithContext("export: " + t.expression);
        for (const auto& im : *images) {
          if (im.state == session::ImageState::kVerified && !im.path.empty()) t.photos.emplace_back(im.serial, im.path);
        }
        takes.push_back(std::move(t));
      }
      if (takes.empty()) {
        return MakeError(ErrorCode::kNotFound, fmt::format("export: {}/session.json names no capture with its cameras "
                                                           "(re-run `recon session`)", so.string()));
      }
      FR_ASSIGN_OR_RETURN(auto photos, ExportMultiView(takes, index, a.out));
      Logger("recon.export")->info("{} as identity {}: {} photos of {} captures", subject, index, photos, takes.size());
    }
  }
  return OkStatus();
}

}  // namespace facerig::recon
