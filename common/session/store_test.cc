#include "common/session/store.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "common/db/sqlite.h"

namespace facerig::session {
namespace {
namespace fs = std::filesystem;

std::unique_ptr<Store> Fresh(const std::string& name) {
  fs::path dir = fs::path(FACERIG_BINARY_DIR) / "test-tmp/store";
  fs::create_directories(dir);
  fs::remove(dir / (name + ".sqlite"));
  auto s = Store::Open(dir / (name + ".sqlite"));
  EXPECT_TRUE(s.ok());
  return std::move(s).value();
}

// A capture row of `kind` ("subject" | "calibration") fired by `trigger`.
CaptureRow Capture(const std::string& kind, const std::string& trigger) {
  CaptureRow c;
  c.kind = kind;
  c.trigger_id = trigger;
  c.wall_time = "2026-12-21T10:00:00Z";
  c.folder = "/tmp/" + trigger;
  return c;
}

TEST(Store, SubjectsNeedSafeIdsAndConsent) {
  auto s = Fresh("subjects");
  SubjectInfo a;
  a.code = "S0001";
  a.age = 31;
  a.consent_scope = "research";
  ASSERT_TRUE(s->AddSubject(a).ok());
  auto dup = s->AddSubject(a);
  ASSERT_FALSE(dup.ok());
  EXPECT_EQ(dup.error().code, ErrorCode::kAlreadyExists);
  SubjectInfo bad = a;
  bad.code = "../../etc";
  EXPECT_EQ(s->AddSubject(bad).error().code, ErrorCode::kInvalidArgument);
  SubjectInfo noconsent;
  noconsent.code = "S0002";
  EXPECT_EQ(s->AddSubject(noconsent).error().code, ErrorCode::kFailedPrecondition);
  auto all = s->ListSubjects();
  ASSERT_EQ(all->size(), 1u);
  EXPECT_EQ((*all)[0].age, 31);
}

TEST(Store, SessionCaptureAndImageLifecycle) {
  auto s = Fresh("session");
  SubjectInfo a;
  a.code = "S0009";
  a.consent_scope = "research";
  ASSERT_TRUE(s->AddSubject(a).ok());
  EXPECT_FALSE(s->StartSession("S9999", "/data", FaceScapeProtocol()).ok());
  auto sess = s->StartSession("S0009", "/data", FaceScapeProtocol());
  ASSERT_TRUE(sess.ok()) << sess.error().ToString();
  EXPECT_EQ(sess->folder.rfind("/data/subjects/S0009/S0009_", 0), 0u);
  EXPECT_FALSE(s->StartSession("S0009", "/data", FaceScapeProtocol()).ok());  // one open at a time
  auto ex = s->Expressions(sess->id);
  ASSERT_EQ(ex->size(), 20u);
  EXPECT_EQ((*ex)[0].name, "neutral");
  EXPECT_EQ((*ex)[19].name, "brow_lower");
  EXPECT_EQ((*ex)[1].status, ExpressionStatus::kPending);
  ASSERT_TRUE(s->SetExpressionStatus((*ex)[1].id, ExpressionStatus::kFlagged).ok());
  EXPECT_EQ((*s->Expressions(sess->id))[1].status, ExpressionStatus::kFlagged);

  CaptureRow c;
  c.session_id = sess->id;
  c.expression_id = (*ex)[1].id;
  c.kind = "subject";
  c.trigger_id = "T1";
  c.status = CaptureStatus::kFiring;
  c.wall_time = "now";
  std::vector<ImageRow> imgs(68);
  for (int i = 0; i < 68; ++i) {
    imgs[i].camera_index = i;
    imgs[i].serial = "SN" + std::to_string(i);
    imgs[i].position = "P" + std::to_string(i);
  }
  auto id = s->CreateCapture(c, imgs);
  ASSERT_TRUE(id.ok()) << id.error().ToString();
  c.trigger_id = "T1";
  EXPECT_FALSE(s->CreateCapture(c, imgs).ok());  // trigger ids are unique
  auto rows = s->ImagesOf(*id);
  ASSERT_EQ(rows->size(), 68u);
  EXPECT_EQ((*rows)[5].state, ImageState::kExpected);
  ASSERT_TRUE(s->SetImageOnCamera((*rows)[5].id, "/DCIM/100CANON", "IMG_0001.JPG").ok());
  ASSERT_TRUE(s->SetImageDownloaded((*rows)[5].id, "/x.jpg", 10, "ab").ok());
  ASSERT_TRUE(s->SetImageState((*rows)[5].id, ImageState::kVerified).ok());
  EXPECT_EQ(s->UnfinishedImages()->size(), 67u);
  EXPECT_EQ(*s->CountImages(ImageState::kVerified), 1);
  EXPECT_EQ(s->ClaimedCardFiles("SN5")->at(0), "/DCIM/100CANON/IMG_0001.JPG");
  // The fired record: the verdict, every body's timing and `downloading`, together.
  CaptureTiming t;
  t.spread_ms = 7.5;
  t.flags = "spread,late_release:P3";
  std::vector<ImageTiming> fired;
  for (const auto& r : *rows) fired.push_back({r.id, 100 + r.camera_index, 200 + r.camera_index, 300 + r.camera_index});
  ASSERT_TRUE(s->RecordFired(*id, t, fired).ok());
  auto recorded = s->GetCapture(*id);
  EXPECT_EQ(recorded->status, CaptureStatus::kDownloading);
  EXPECT_EQ(recorded->timing_flags, "spread,late_release:P3");
  EXPECT_DOUBLE_EQ(recorded->spread_ms, 7.5);
  EXPECT_EQ(s->ImagesOf(*id)->at(7).exposure_ns, 307);
  // An image of another capture is not touched (the ids are checked against the capture).
  std::vector<ImageTiming> stray = fired;
  for (auto& x : stray) x.exposure_ns = 999;
  ASSERT_TRUE(s->RecordFired(*id + 1, t, stray).ok());
  EXPECT_EQ(s->ImagesOf(*id)->at(7).exposure_ns, 307);
  ASSERT_TRUE(s->FinishCapture(*id, CaptureStatus::kFlagged, 7.5, "spread").ok());
  auto got = s->GetCapture(*id);
  EXPECT_EQ(got->expression, "smile");
  EXPECT_DOUBLE_EQ(got->spread_ms, 7.5);
  ASSERT_TRUE(s->CloseSession(sess->id).ok());
  EXPECT_FALSE(s->OpenSession()->has_value());
  EXPECT_EQ(*s->IntegrityCheck(), "ok");
}

// The one status rule of capture and resume.
TEST(Store, StatesHaveOneNameEach) {
  for (ImageState s : {ImageState::kExpected, ImageState::kOnCamera, ImageState::kDownloaded, ImageState::kVerified,
                       ImageState::kMissing, ImageState::kCorrupt, ImageState::kFailed}) {
    EXPECT_EQ(ParseImageState(ImageStateName(s)), s);
    EXPECT_EQ(nlohmann::json(s).get<std::string>(), ImageStateName(s));
  }
  for (CaptureStatus s : {CaptureStatus::kFiring, CaptureStatus::kDownloading, CaptureStatus::kComplete,
                          CaptureStatus::kFlagged, CaptureStatus::kFailed}) {
    EXPECT_EQ(ParseCaptureStatus(CaptureStatusName(s)), s);
  }
  for (ExpressionStatus s : {ExpressionStatus::kPending, ExpressionStatus::kDone, ExpressionStatus::kFlagged}) {
    EXPECT_EQ(ParseExpressionStatus(ExpressionStatusName(s)), s);
  }
  for (TargetKind k : {TargetKind::kNone, TargetKind::kSphere, TargetKind::kBoard}) {
    EXPECT_EQ(ParseTargetKind(TargetKindName(k)), k);
  }
  EXPECT_EQ(ImageStateName(ImageState::kOnCamera), std::string("on_camera"));
  EXPECT_FALSE(ParseImageState("bogus").has_value());
  EXPECT_FALSE(IsFinal(ImageState::kDownloaded));
  EXPECT_TRUE(IsFinal(ImageState::kMissing));
}

TEST(Store, DeriveCaptureStatus) {
  EXPECT_EQ(DeriveCaptureStatus(68, 68, {}), CaptureStatus::kComplete);
  EXPECT_EQ(DeriveCaptureStatus(68, 68, {"spread_unmeasured", "slow_bus:3"}), CaptureStatus::kComplete);  // warnings
  EXPECT_EQ(DeriveCaptureStatus(68, 68, {"spread"}), CaptureStatus::kFlagged);
  EXPECT_EQ(DeriveCaptureStatus(68, 68, {"interrupted"}), CaptureStatus::kFlagged);
  EXPECT_EQ(DeriveCaptureStatus(67, 68, {}), CaptureStatus::kFlagged);
  EXPECT_EQ(DeriveCaptureStatus(0, 68, {"spread"}), CaptureStatus::kFailed);
  EXPECT_EQ(SplitFlags("spread,,late_release:F01"), (std::vector<std::string>{"spread", "late_release:F01"}));
  EXPECT_EQ(JoinFlags(SplitFlags("a,b")), "a,b");
  EXPECT_TRUE(SplitFlags("").empty());
}

// Board shots and target placements are runs of their own kind (a board run started after a target run
// does not hide it), and an intrinsic calibration reads back with its bodies.
TEST(Store, TargetAndBoardRunsAndIntrinsicCalibrations) {
  auto s = Fresh("target_runs");
  auto add = [&](TargetKind kind, int pose, const std::string& trigger) {
    CaptureRow c;
    c.kind = "calibration";
    c.target = kind;
    c.target_pose = pose;
    c.trigger_id = trigger;
    c.wall_time = "2026-12-20T10:00:00Z";
    c.folder = "/tmp/" + trigger;
    auto id = s->CreateCapture(c, {});
    EXPECT_TRUE(id.ok()) << id.error().ToString();
    return *id;
  };
  add(TargetKind::kSphere, 0, "T1");
  int64_t t2 = add(TargetKind::kSphere, 0, "T2");
  add(TargetKind::kSphere, 1, "T3");
  int64_t b0 = add(TargetKind::kBoard, 0, "B0");
  add(TargetKind::kBoard, 1, "B1");
  auto sphere = s->LatestTargetRun(TargetKind::kSphere);
  ASSERT_TRUE(sphere.ok());
  ASSERT_EQ(sphere->size(), 2u);
  EXPECT_EQ(sphere->front().id, t2);
  EXPECT_EQ(sphere->back().target_pose, 1);
  auto board = s->LatestTargetRun(TargetKind::kBoard);
  ASSERT_EQ(board->size(), 2u);
  EXPECT_EQ(board->front().id, b0);
  EXPECT_EQ(board->front().target, TargetKind::kBoard);
  EXPECT_EQ(*s->LatestIntrinsicCalibration(), std::nullopt);
  IntrinsicCalibrationRow row;
  row.first_capture_id = b0;
  row.last_capture_id = b0 + 1;
  row.folder = "/tmp/B0/intrinsics";
  row.cameras = 2;
  row.median_rms_px = 0.05;
  CameraIntrinsicsRow a{"SN1", "F00", 540, 360, 1285.1, 1285.1, 271.7, 180.2, 0.02, -0.1, 0.001, -0.002, 8, 0.04};
  CameraIntrinsicsRow b{"SN2", "F01", 540, 360, 1290.0, 1290.0, 270.0, 181.0, 0, 0, 0, 0, 7, 0.06};
  ASSERT_TRUE(s->SaveIntrinsicCalibration(row, {a, b}).ok());
  row.median_rms_px = 0.07;
  auto id2 = s->SaveIntrinsicCalibration(row, {b});
  ASSERT_TRUE(id2.ok());
  auto latest = s->LatestIntrinsicCalibration();
  ASSERT_TRUE(latest.ok() && latest->has_value());
  EXPECT_EQ((*latest)->first.id, *id2);
  ASSERT_EQ((*latest)->second.size(), 1u);
  EXPECT_EQ((*latest)->second[0].serial, "SN2");
  EXPECT_EQ((*latest)->second[0].views, 7);
  // A body without a valid size is refused by the schema, and nothing of that calibration is kept.
  CameraIntrinsicsRow bad = a;
  bad.width = 0;
  EXPECT_FALSE(s->SaveIntrinsicCalibration(row, {b, bad}).ok());
  EXPECT_EQ((*s->LatestIntrinsicCalibration())->first.id, *id2);
}

TEST(Store, RawScansOnePerCaptureAndContent) {
  auto s = Fresh("raw_scans");
  auto cap = s->CreateCapture(Capture("subject", "T9"), {});
  ASSERT_TRUE(cap.ok()) << cap.error().ToString();
  EXPECT_TRUE(s->RawScansOf(*cap)->empty());
  RawScanRow r;
  r.capture_id = *cap;
  r.created_at = "2026-12-21T11:00:00Z";
  r.calibration_id = 3;
  r.path = "/out/neutral/scan.ply";
  r.sha256 = "aa";
  r.bytes = 1000;
  r.vertices = 12;
  r.faces = 20;
  r.area_mm2 = 5.5;
  r.extent_mm[0] = 150;
  r.extent_mm[1] = 210;
  r.extent_mm[2] = 120;
  r.fused_points = 99;
  r.poisson_depth = 9;
  r.footprint_mm = 0.78;
  r.seconds = 61.5;
  r.recon_version = "test";
  auto id1 = s->RecordRawScan(r);
  ASSERT_TRUE(id1.ok()) << id1.error().ToString();
  // The same content again (a resumed session) updates its row; a new scan adds one.
  r.seconds = 62.0;
  EXPECT_EQ(*s->RecordRawScan(r), *id1);
  RawScanRow r2 = r;
  r2.sha256 = "bb";
  r2.created_at = "2026-12-21T12:00:00Z";
  r2.source = RawScanSource::kSimTruth;
  auto id2 = s->RecordRawScan(r2);
  ASSERT_TRUE(id2.ok());
  EXPECT_NE(*id2, *id1);
  auto rows = s->RawScansOf(*cap);
  ASSERT_TRUE(rows.ok());
  ASSERT_EQ(rows->size(), 2u);
  EXPECT_EQ((*rows)[0].id, *id2);  // newest first
  EXPECT_EQ((*rows)[0].source, RawScanSource::kSimTruth);
  const RawScanRow& got = (*rows)[1];
  EXPECT_EQ(got.sha256, "aa");
  EXPECT_EQ(got.calibration_id, 3);
  EXPECT_EQ(got.vertices, 12);
  EXPECT_EQ(got.faces, 20);
  EXPECT_DOUBLE_EQ(got.extent_mm[1], 210);
  EXPECT_EQ(got.poisson_depth, 9);
  EXPECT_DOUBLE_EQ(got.seconds, 62.0);
  EXPECT_EQ(got.source, RawScanSource::kMvs);
  // A scan of a capture that does not exist is refused (foreign key).
  RawScanRow orphan = r;
  orphan.capture_id = *cap + 100;
  orphan.sha256 = "cc";
  EXPECT_FALSE(s->RecordRawScan(orphan).ok());
}

// A rig calibration and its cameras, with what decided that a camera moved.
TEST(Store, RigCalibrationKeepsEachCamerasMovement) {
  auto s = Fresh("rig_calib");
  auto cap = s->CreateCapture(Capture("calibration", "T1"), {});
  ASSERT_TRUE(cap.ok()) << cap.error().ToString();
  RigCalibrationRow row;
  row.first_capture_id = row.last_capture_id = *cap;
  row.folder = "/tmp/T1/geometry";
  row.cameras = 1;
  row.median_reproj_px = 0.17;
  row.scale_source = "target";
  row.moved = "F07";
  CameraGeometryRow g;
  g.serial = "SN7";
  g.position = "F07";
  g.reproj_px = 0.15;
  g.observations = 900;
  g.moved_mm = 2.5;
  g.moved_deg = 0.05;
  g.moved_image_px = 4.12;
  g.moved_threshold_px = 2.26;
  auto id = s->SaveRigCalibration(row, {g});
  ASSERT_TRUE(id.ok()) << id.error().ToString();
  s.reset();
  auto db = Database::Open(fs::path(FACERIG_BINARY_DIR) / "test-tmp/store/rig_calib.sqlite");
  ASSERT_TRUE(db.ok()) << db.error().ToString();
  auto st = db->Prepare(
      "SELECT position, moved_mm, moved_image_px, moved_threshold_px FROM camera_geometry WHERE calibration_id = ?");
  ASSERT_TRUE(st.ok()) << st.error().ToString();
  st->Bind(1, *id);
  auto step = st->Step();
  ASSERT_TRUE(step.ok() && *step);
  EXPECT_EQ(st->ColumnText(0), "F07");
  EXPECT_DOUBLE_EQ(st->ColumnDouble(1), 2.5);
  EXPECT_DOUBLE_EQ(st->ColumnDouble(2), 4.12);
  EXPECT_DOUBLE_EQ(st->ColumnDouble(3), 2.26);
}

TEST(Store, CalibrationsNewestWins) {
  auto s = Fresh("calib");
  EXPECT_EQ(s->LatestCalibration()->first, 0);
  ASSERT_TRUE(s->SaveCalibration(10, {{"A", {60.5, 0.1, 10}}}).ok());
  ASSERT_TRUE(s->SaveCalibration(10, {{"A", {61.5, 0.1, 10}}, {"B", {95, 0.2, 9}}}).ok());
  auto latest = s->LatestCalibration();
  EXPECT_EQ(latest->second.size(), 2u);
  EXPECT_DOUBLE_EQ(latest->second.at("A").lag_ms, 61.5);
}

// What recon opens: rigd's database, read only, at this build's schema.
TEST(Store, ReadOnlyOpenReadsRefusesWritesAndOtherSchemas) {
  const fs::path db = fs::path(FACERIG_BINARY_DIR) / "test-tmp/store/readonly.sqlite";
  {
    auto rw = Fresh("readonly");
    SubjectInfo s;
    s.code = "S0001";
    s.consent_scope = "research";
    ASSERT_TRUE(rw->AddSubject(s).ok());
  }
  auto ro = Store::OpenReadOnly(db);
  ASSERT_TRUE(ro.ok()) << ro.error().ToString();
  auto subjects = (*ro)->ListSubjects();
  ASSERT_TRUE(subjects.ok());
  EXPECT_EQ(subjects->size(), 1u);
  SubjectInfo other;
  other.code = "S0002";
  other.consent_scope = "research";
  auto w = (*ro)->AddSubject(other);
  ASSERT_FALSE(w.ok());
  EXPECT_NE(w.error().message.find("readonly"), std::string::npos) << w.error().ToString();
  ro->reset();
  EXPECT_EQ((*Store::OpenReadOnly(db))->ListSubjects()->size(), 1u);  // nothing was written

  // A newer schema (written by a later facerig), an older one, and no database at all.
  auto refused_after = [&](const char* sql, const std::string& says) {
    {
      auto d = Database::Open(db);
      ASSERT_TRUE(d.ok());
      ASSERT_TRUE(d->ExecScript(sql).ok());
    }
    auto r = Store::OpenReadOnly(db);
    ASSERT_FALSE(r.ok()) << sql;
    EXPECT_NE(r.error().message.find(says), std::string::npos) << r.error().ToString();
  };
  refused_after("INSERT INTO schema_version(version) VALUES (999);", "newer");
  refused_after("DELETE FROM schema_version WHERE version >= 2;", "start rigd");
  EXPECT_EQ(Store::OpenReadOnly(db.parent_path() / "none.sqlite").error().code, ErrorCode::kNotFound);
}

}  // namespace
}  // namespace facerig::session
