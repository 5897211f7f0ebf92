// Moving files from the cards to disk without losing one. Per capture, one task per body (on threads the
// downloader keeps, one per body, so that a capture does not wait for 68 thread starts): wait for its
// FILE_ADDED, read it over USB holding one of the bus's `per_bus` slots (the largest waiting file of
// the bus first, so that a capture ends with a small file's write and verify), record the card file
// (state on_camera) while the read is on the bus, write each piece to a temporary file and checksum it
// as it arrives (so that little is left to write after the last byte), check the whole (JPEG
// structure, size, EXIF serial), commit it atomically (fsync, rename, dir fsync; a file that fails its
// check is never committed) (downloaded), read it back and compare (verified), and only then delete
// it from the card. A file that fails its check is re-read `retries` times, then kept beside the capture as
// <name>.corrupt and marked corrupt. A host disk below its reserve stops the download with the file still on the card
// (resumable), never a torn write.
//
// Resume(): after a restart, every image SQLite does not call verified is finished from what is on
// disk and on the cards: a downloaded file is re-verified, an on_camera file re-read, and an expected
// image takes the oldest card file no image has claimed. A restart can also come between an image's
// 'verified' and its card delete: the verified images of the captures it resumes that are still on
// their cards are deleted then (event card_swept).
//
// Late photos. A body whose photo has not come within capture.file_timeout_ms is marked `missing`, but
// when its exposure was measured (an X-sync edge) the photo is still owed: a body writes its photos in
// the order it takes them, so its next card file belongs to that image, not to the capture being
// downloaded. FetchCapture downloads such a file into the capture it belongs to (event late_file, the
// capture's `missing:<pos>` flag cleared and its status derived again) and then waits for this trigger's
// own file; Resume() does the same from the card listing (Store::LateFileCandidates). The debt is kept
// in SQLite (images.photo_owed) and ends when the photo comes, download.late_photo_s after the exposure,
// or when a restart does not find it on the card (a body writes its card whatever the host does, so a
// photo not there by then is not coming). Without exposure feedback a missed trigger cannot be told
// from a late photo, and nothing is owed.
#pragma once

#include <atomic>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/base/time.h"
#include "common/session/layout.h"
#include "common/session/store.h"
#include "rigd/camera/camera_worker.h"
#include "rigd/config/daemon_config.h"
#include "rigd/usb/recovery.h"

namespace facerig::rigd {

// The session library's records and layout, as rigd writes them (common/session).
using session::CameraGeometryRow;
using session::CaptureFlag;
using session::CaptureRow;
using session::CaptureStatus;
using session::CaptureTiming;
using session::ExpressionInfo;
using session::FaceScapeProtocol;
using session::FlagKind;
using session::ImageRow;
using session::ImageState;
using session::Layout;
using session::RigCalibrationRow;
using session::SessionInfo;
using session::Store;
using session::SubjectInfo;

// Free bytes for new files under a folder (statvfs, or the simulator's view).
using FreeSpaceFn = std::function<Result<uint64_t>(const std::filesystem::path&)>;
// Progress and problems, as JSON events for the control socket's subscribers.
using EventSink = std::function<void(const nlohmann::json&)>;

// One transfer's bus and its own time (OwnTimer: not its wait for a CPU).
struct TransferSample {
  int bus = 0;
  int camera_index = 0;
  uint64_t bytes = 0;
  MonoNs own_ns = 0;
};

// The buses of one capture's transfers that are slow in themselves. A bus's rate is the median of its
// transfers' rates (bytes over own time): robust to the few transfers whose thread slept on a lock held
// by a preempted thread. It is slow when under `min_mb_per_s` and, on a rig of 3 or more buses, also
// under half the median rate of the buses: a host too busy to keep up slows every bus alike, a bad hub
// or cable one. Returns (bus, MB/s) pairs.
std::vector<std::pair<int, double>> SlowBuses(const std::vector<TransferSample>& samples, double min_mb_per_s);

// A photo of an earlier capture that came after its download gave it up, downloaded into that capture.
struct LateFile {
  int64_t capture_id = 0;
  std::string position;
  std::string card_name;
  bool verified = false;
};

struct DownloadResult {
  int verified = 0;
  int total = 0;
  std::vector<LateFile> late_files;  // earlier captures' photos this download came across
  std::vector<std::string> flags;  // "missing:F03", "corrupt:S10", "extra:F01", "disk_full", ...
  std::vector<std::string> errors; // human-readable, one per problem
};

class Downloader {
 public:
  Downloader(const DownloadOptions& options, double reserve_mb, Store* store, std::vector<CameraWorker*> cameras,
             FreeSpaceFn free_space, EventSink events);
  ~Downloader();

  // Fetches one file per body for `capture` (whose `images` rows were created `expected`). Waits for
  // FILE_ADDED until `file_deadline`. Blocks until every image is in a final or resumable state.
  DownloadResult FetchCapture(const CaptureRow& capture, const std::vector<ImageRow>& images, MonoNs file_deadline);

  // Finishes what a previous run left (see above). Returns the captures it touched.
  Result<std::vector<int64_t>> Resume();

  // Stop taking new files (SIGTERM): transfers in flight finish, the rest stays on_camera/expected.
  void RequestStop() { stop_ = true; }
  bool stopping() const { return stop_; }
  // A body that stops answering mid-capture climbs this ladder (reset, power cycle, quarantine) before
  // its image is given up as resumable; nullptr: it is only marked offline.
  void SetRecovery(RecoveryLadder* ladder) { recovery_ = ladder; }
  // Bytes written since start (for throughput benchmarks).
  uint64_t bytes_written() const { return bytes_written_; }

 private:
  class BusSlots;
  class TaskPool;
  class PieceQueue;
  // Downloads, checks, stores and verifies the file of `row` from `file`; updates SQLite.
  // `sample` (may be null) gets the successful transfer's bytes and own time. `while_reading` (may be
  // empty) runs once the first read is on the bus, before anything else is stored about the image.
  Status FetchOne(const CaptureRow& capture, const ImageRow& row, const CardFile& file, std::string* flag,
                  TransferSample* sample = nullptr, const std::function<void()>& while_reading = {});
  // Flags, notes and logs the slow buses of a capture's transfers (SlowBuses).
  void JudgeBuses(const CaptureRow& capture, const std::vector<TransferSample>& samples, DownloadResult* result);
  std::filesystem::path ImagePath(const CaptureRow& capture, const ImageRow& row) const;
  // Deletes a verified image's file from its body's card and records that it is gone (images.card_deleted).
  // The value is the delete's own outcome (on failure the card keeps the file: nothing is lost); the
  // error is a journal write that failed.
  Result<Status> DeleteFromCard(CameraWorker* w, int64_t image_id, const CardFile& file);
  // Deletes the verified images of `captures` still on their cards (a restart between verify and delete).
  Status SweepVerifiedOffCards(const std::set<int64_t>& captures);

  // Runs the ladder for `w` after `error` if it is a transport failure; true if the body answers again.
  bool Recovered(CameraWorker* w, const Error& error);

  // An image whose photo is owed by its body (see "Late photos" above).
  struct Owed {
    CaptureRow capture;
    ImageRow row;
  };
  void Owe(const CaptureRow& capture, const ImageRow& row);
  std::optional<Owed> NextOwed(int camera_index);
  // Downloads `file` into the owed image's own capture, then derives that capture's flags and status
  // (and its expression's, when it is the latest take) again.
  LateFile AdoptLateFile(const Owed& owed, const CardFile& file);
  // After late photos of `positions` were downloaded into a finished capture: their image flags and the
  // capture's status (and its expression's, when it is the latest take) from what SQLite now holds. A
  // capture still firing or downloading is left to its own finish.
  Status RefreshAfterLateFiles(int64_t capture_id, const std::set<std::string>& positions);

  DownloadOptions options_;
  RecoveryLadder* recovery_ = nullptr;
  uint64_t reserve_bytes_;
  Store* store_;
  std::vector<CameraWorker*> cameras_;
  FreeSpaceFn free_space_;
  EventSink events_;
  std::map<int, std::unique_ptr<BusSlots>> slots_;
  std::unique_ptr<TaskPool> pool_;  // one thread per body, for FetchCapture's tasks
  std::atomic<bool> stop_{false};
  std::atomic<uint64_t> bytes_written_{0};
  std::vector<std::atomic<uint64_t>> last_bytes_;  // per body, its last file's size (0: none yet)
  std::mutex owed_mu_;
  std::vector<std::deque<Owed>> owed_;  // per body, the images whose photo it still owes, oldest first
};

// The flags ("<state>:<position>") of every image of a capture that is not verified.
std::vector<std::string> ImageFlags(const std::vector<ImageRow>& images);
// The flag kind that names an image left in `state` (expected, on_camera, downloaded, missing, ...).
FlagKind ImageFlagKind(ImageState state);

}  // namespace facerig::rigd
