#include "rigd/download/downloader.h"

#include <fmt/format.h>

#include <algorithm>
#include <deque>
#include <memory>
#include <optional>
#include <set>
#include <thread>

#include "common/base/log.h"
#include "common/base/stats.h"
#include "common/fs/atomic_file.h"
#include "common/fs/checksum.h"
#include "common/jpeg/jpeg_file.h"

namespace facerig::rigd {
namespace fs = std::filesystem;

// A bus's transfer slots. Waiters are served largest file first (then in arrival order): the bus
// carries the same bytes in any order, but the capture's tail after the bus is done is the last file's
// write and verify, shortest for a small file. A freed slot wakes only the waiter next in line (each
// waits on its own condition variable), so a handoff is one wake-up, not the whole bus's.
class Downloader::BusSlots {
 public:
  explicit BusSlots(int n) : free_(n) {}
  void Acquire(uint64_t bytes) {
    std::unique_lock lock(mu_);
    std::condition_variable mine;
    auto me = waiting_.emplace(Key{bytes, next_ticket_++}, &mine).first;
    mine.wait(lock, [&] { return free_ > 0 && waiting_.begin() == me; });
    waiting_.erase(me);
    --free_;
    if (free_ > 0 && !waiting_.empty()) waiting_.begin()->second->notify_one();  // the next may go too
  }
  void Release() {
    std::lock_guard lock(mu_);
    ++free_;
    if (!waiting_.empty()) waiting_.begin()->second->notify_one();
  }

 private:
  struct Key {
    uint64_t bytes;
    uint64_t ticket;
    bool operator<(const Key& o) const { return bytes != o.bytes ? bytes > o.bytes : ticket < o.ticket; }
  };
  std::mutex mu_;
  int free_;
  uint64_t next_ticket_ = 0;
  std::map<Key, std::condition_variable*> waiting_;
};

// Threads kept for FetchCapture's per-body tasks. Each task blocks on its body (FILE_ADDED, the bus),
// so there is one thread per body and no task waits for another to finish.
class Downloader::TaskPool {
 public:
  explicit TaskPool(size_t threads) {
    for (size_t i = 0; i < threads; ++i) threads_.emplace_back([this] { Run(); });
  }
  ~TaskPool() {
    {
      std::lock_guard lock(mu_);
      quit_ = true;
    }
    cv_.notify_all();
    for (auto& t : threads_) t.join();
  }
  // Runs the tasks (at once while threads are free) and returns when all of them have returned; calls
  // from two threads each wait for their own tasks only.
  void RunAll(std::vector<std::function<void()>> tasks) {
    size_t left = tasks.size();
    std::condition_variable done;
    std::unique_lock lock(mu_);
    for (auto& t : tasks) {
      queue_.push_back([this, t = std::move(t), &left, &done] {
        t();
        std::lock_guard l(mu_);
        if (--left == 0) done.notify_all();
      });
    }
    cv_.notify_all();
    done.wait(lock, [&] { return left == 0; });
  }

 private:
  void Run() {
    std::unique_lock lock(mu_);
    while (true) {
      cv_.wait(lock, [&] { return quit_ || !queue_.empty(); });
      if (quit_) return;
      std::function<void()> task = std::move(queue_.front());
      queue_.pop_front();
      lock.unlock();
      task();
      lock.lock();
    }
  }
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> queue_;
  bool quit_ = false;
  std::vector<std::thread> threads_;
};

// A file's pieces, from the body's thread (which only reads) to the thread that checksums and writes
// them. Unbounded: a file is at most a few tens of MB and is held whole anyway for its checks.
class Downloader::PieceQueue {
 public:
  // Closes the queue when the reading task is gone, whether or not it ever ran.
  struct Closer {
    explicit Closer(std::shared_ptr<PieceQueue> queue) : q(std::move(queue)) {}
    ~Closer() { q->Close(); }
    std::shared_ptr<PieceQueue> q;
  };
  void Push(std::string_view piece) {
    std::lock_guard lock(mu_);
    pieces_.emplace_back(piece);
    cv_.notify_one();
  }
  void Close() {
    std::lock_guard lock(mu_);
    closed_ = true;
    cv_.notify_one();
  }
  // The next piece; nullopt once the queue is closed and empty.
  std::optional<std::string> Pop() {
    std::unique_lock lock(mu_);
    cv_.wait(lock, [&] { return closed_ || !pieces_.empty(); });
    if (pieces_.empty()) return std::nullopt;
    std::string p = std::move(pieces_.front());
    pieces_.pop_front();
    return p;
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::string> pieces_;
  bool closed_ = false;
};

Downloader::Downloader(const DownloadOptions& options, double reserve_mb, Store* store,
                       std::vector<CameraWorker*> cameras, FreeSpaceFn free_space, EventSink events)
    : options_(options),
      reserve_bytes_(static_cast<uint64_t>(reserve_mb * 1e6)),
      store_(store),
      cameras_(std::move(cameras)),
      free_space_(std::move(free_space)),
      events_(std::move(events)) {
  for (CameraWorker* w : cameras_) {
    if (!slots_.count(w->spec().usb_bus)) slots_[w->spec().usb_bus] = std::make_unique<BusSlots>(options_.per_bus);
  }
  pool_ = std::make_unique<TaskPool>(cameras_.size());
  last_bytes_ = std::vector<std::atomic<uint64_t>>(cameras_.size());
  owed_ = std::vector<std::deque<Owed>>(cameras_.size());
}

Downloader::~Downloader() = default;

fs::path Downloader::ImagePath(const CaptureRow& capture, const ImageRow& row) const {
  return Layout::ImagePath(capture.folder, row.position, row.serial);
}

FlagKind ImageFlagKind(ImageState state) {
  switch (state) {
    case ImageState::kExpected:
      return FlagKind::kExpected;
    case ImageState::kOnCamera:
      return FlagKind::kOnCamera;
    case ImageState::kDownloaded:
      return FlagKind::kDownloaded;
    case ImageState::kMissing:
      return FlagKind::kMissing;
    case ImageState::kCorrupt:
      return FlagKind::kCorrupt;
    case ImageState::kVerified:  // not a flag; never asked for
    case ImageState::kFailed:
      return FlagKind::kFailed;
  }
  return FlagKind::kFailed;
}

std::vector<std::string> ImageFlags(const std::vector<ImageRow>& images) {
  std::vector<std::string> flags;
  for (const ImageRow& r : images) {
    if (r.state != ImageState::kVerified)
      flags.push_back(CaptureFlag::Camera(ImageFlagKind(r.state), r.position).ToString());
  }
  return flags;
}

bool Downloader::Recovered(CameraWorker* w, const Error& error) {
  if (!recovery_ || !IsTransportError(error) || stop_) return false;
  RecoveryOutcome o = recovery_->Recover(*w, error.ToString());
  return o == RecoveryOutcome::kReset || o == RecoveryOutcome::kPowerCycle;
}

std::vector<std::pair<int, double>> SlowBuses(const std::vector<TransferSample>& samples, double min_mb_per_s) {
  if (min_mb_per_s <= 0) return {};
  // A bus's rate is the median of its transfers' rates: a transfer whose thread slept on a lock held by
  // a preempted thread (time OwnTimer cannot tell from the bus's) is an outlier, not the bus.
  std::map<int, std::vector<double>> per_bus;  // bus -> MB/s of each transfer
  for (const TransferSample& t : samples) {
    if (t.own_ns > 0 && t.bytes > 0) {
      per_bus[t.bus].push_back(static_cast<double>(t.bytes) / 1e6 / (static_cast<double>(t.own_ns) / 1e9));
    }
  }
  std::vector<std::pair<int, double>> rates;
  std::vector<double> r;
  for (auto& [bus, v] : per_bus) {
    rates.push_back({bus, UpperMedian(v)});
    r.push_back(rates.back().second);
  }
  if (rates.empty()) return {};
  const double rig_median = UpperMedian(r);
  std::vector<std::pair<int, double>> slow;
  for (const auto& [bus, mbps] : rates) {
    if (mbps < min_mb_per_s && (rates.size() < 3 || mbps < 0.5 * rig_median)) slow.push_back({bus, mbps});
  }
  return slow;
}

void Downloader::JudgeBuses(const CaptureRow& capture, const std::vector<TransferSample>& samples,
                            DownloadResult* result) {
  for (const auto& [bus, mbps] : SlowBuses(samples, options_.min_mb_per_s)) {
    std::string msg = fmt::format("slow USB transfer: bus {} moved {:.2f} MB/s (download.min_mb_per_s {:.1f}, and "
                                  "under half the other buses' rate): check its hub and cable",
                                  bus, mbps, options_.min_mb_per_s);
    for (const TransferSample& t : samples) {
      if (t.bus == bus) cameras_.at(t.camera_index)->Note(MakeError(ErrorCode::kIo, msg));
    }
    store_->LogEvent("slow_bus", "", capture.id, msg);
    result->flags.push_back(CaptureFlag::Bus(FlagKind::kSlowBus, bus).ToString());
  }
}

Status Downloader::FetchOne(const CaptureRow& capture, const ImageRow& row, const CardFile& file, std::string* flag,
                            TransferSample* sample, const std::function<void()>& while_reading) {
  CameraWorker* w = cameras_.at(row.camera_index);
  fs::path path = ImagePath(capture, row);
  std::string data;
  std::optional<AtomicFileWriter> out;  // the checked file, written but not yet committed
  std::string sha;
  Status last = OkStatus();
  // A disk problem while streaming: the file stays on the card. `disk_full`: no room (the reserve, ENOSPC, or
  // free space unknown).
  Status disk = OkStatus();
  bool disk_full = false;
  for (int attempt = 0; attempt <= options_.retries; ++attempt) {
    BusSlots& slots = *slots_.at(w->spec().usb_bus);
    // The body's own thread waits for the bus slot and gives it up the moment its read ends: the next
    // body's read starts without a hop through this thread. The transfer's own time is timed there
    // too: not its wait in the queue or for the slot, nor the time the thread waited for a CPU, so that
    // a busy host does not pass for a slow bus. That thread only reads: it hands each piece over and
    // this one checksums it and writes it to disk while the rest is on the bus, so that the write
    // after the last byte is one piece's, not the file's.
    auto pieces = std::make_shared<PieceQueue>();
    MonoNs own_ns = 0;
    auto reading =
        w->Post([file, &own_ns, &slots, pieces, closer = std::make_shared<PieceQueue::Closer>(pieces)](Camera& c) {
          slots.Acquire(file.bytes);
          OwnTimer t;
          Status r = c.ReadFileTo(file, [&pieces](std::string_view p) {
            pieces->Push(p);
            return OkStatus();
          });
          own_ns = t.ns();
          slots.Release();
          pieces->Close();
          return r;
        });
    if (attempt == 0 && while_reading) while_reading();
    data.clear();
    // The card's listed size (no copy and no fresh pages as the file grows: at 35 MB/s per bus, growing
    // 68 files by doubling cost more than the download); a listing is not trusted past 512 MB.
    data.reserve(std::min<uint64_t>(file.bytes, uint64_t{512} << 20));
    out.reset();
    disk = OkStatus();
    disk_full = false;
    Sha256Hasher hasher;
    uint64_t room = 0;  // bytes the last free-space check allowed for
    while (std::optional<std::string> piece = pieces->Pop()) {
      data += *piece;
      hasher.Update(*piece);
      if (!disk.ok()) continue;  // keep reading: the body's transfer ends on its own
      // Disk space: never write into the reserve (checked for the whole file when the card lists its size).
      if (data.size() > room) {
        const uint64_t need = std::max<uint64_t>(file.bytes, data.size()) - (data.size() - piece->size());
        auto free_b = free_space_(capture.folder);
        if (!free_b.ok() || *free_b < reserve_bytes_ + need) {
          disk_full = true;
          disk = free_b.ok() ? MakeError(ErrorCode::kResourceExhausted,
                                         fmt::format("host disk full: {} MB free under {}, reserve is {} MB; the file "
                                                     "stays on the card",
                                                     *free_b / 1000000, capture.folder, reserve_bytes_ / 1000000))
                             : free_b.error();
          out.reset();
          continue;
        }
        room = data.size() - piece->size() + need;
      }
      if (!out) {
        auto created = AtomicFileWriter::Create(path);
        if (!created.ok()) {
          disk = created.error();
          disk_full = created.error().code == ErrorCode::kResourceExhausted;
          continue;
        }
        out.emplace(std::move(created).value());
      }
      if (Status st = out->Append(*piece); !st.ok()) {
        disk = st;
        disk_full = st.error().code == ErrorCode::kResourceExhausted;
        out.reset();
      }
    }
    Status got = reading.get();
    if (got.ok() && sample) *sample = {w->spec().usb_bus, row.camera_index, data.size(), own_ns};
    if (!got.ok()) {
      out.reset();
      w->Note(got);
      last = got;
      if (IsTransportError(got.error())) {
        if (attempt < options_.retries && Recovered(w, got.error())) continue;  // the ladder brought it back
        break;
      }
      continue;
    }
    auto info = CheckJpeg(data);
    if (info.ok() && !info->exif.body_serial.empty() && info->exif.body_serial != row.serial) {
      info = MakeError(ErrorCode::kCorrupt, fmt::format("EXIF serial {} is not this body's ({})",
                                                        info->exif.body_serial, row.serial));
    }
    if (info.ok() && file.bytes && file.bytes != data.size()) {
      info = MakeError(ErrorCode::kCorrupt,
                       fmt::format("read {} bytes, the card lists {}", data.size(), file.bytes));
    }
    if (info.ok()) {
      last = OkStatus();
      sha = hasher.HexDigest();
      break;
    }
    out.reset();  // a bad copy is never committed
    last = info.error();
  }
  if (!last.ok()) {
    if (last.error().code == ErrorCode::kCorrupt && !data.empty()) {
      // Keep what the body gave us for forensics; the card keeps its copy too.
      fs::path bad = path;
      bad += ".corrupt";
      (void)AtomicWriteFile(bad, data);
      FR_RETURN_IF_ERROR(store_->SetImageState(row.id, ImageState::kCorrupt, last.error().ToString()));
      *flag = CaptureFlag::Camera(FlagKind::kCorrupt, row.position).ToString();
    } else {
      // Transport failure: the file stays on the card and the image on_camera, so Resume() can finish it.
      *flag = CaptureFlag::Camera(FlagKind::kFailed, row.position).ToString();
      FR_RETURN_IF_ERROR(store_->SetImageState(row.id, ImageState::kOnCamera, last.error().ToString()));
    }
    return last.error().WithContext(fmt::format("{} {}", row.position, file.name));
  }
  // The bytes are good: make the copy durable (or say why the disk would not take it).
  if (disk.ok() && !out) disk = MakeError(ErrorCode::kIo, "empty file");
  if (disk.ok()) disk = out->Commit();
  if (!disk.ok()) {
    disk_full = disk_full || disk.error().code == ErrorCode::kResourceExhausted;
    *flag =
        (disk_full ? CaptureFlag::Capture(FlagKind::kDiskFull) : CaptureFlag::Camera(FlagKind::kFailed, row.position))
            .ToString();
    FR_RETURN_IF_ERROR(store_->SetImageState(row.id, ImageState::kOnCamera, disk.error().ToString()));
    return disk;
  }
  bytes_written_ += data.size();
  last_bytes_.at(row.camera_index) = data.size();
  // Verify the copy on disk, not the buffer: read it back and compare byte for byte with what the body
  // sent (whose SHA-256 is the one stored). A second hash would find the same and cost a core at 35 MB/s
  // per bus. The copy is recorded once, verified or not: until then the image is on_camera with its file
  // still on the card, which is what a restart re-reads.
  auto same = FileEquals(path, data);
  if (!same.ok() || !*same) {
    *flag = CaptureFlag::Camera(FlagKind::kFailed, row.position).ToString();
    FR_RETURN_IF_ERROR(store_->SetImageDownloaded(row.id, path.string(), static_cast<int64_t>(data.size()), sha,
                                                  ImageState::kDownloaded, "read-back checksum mismatch"));
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: read-back checksum mismatch", path.string()));
  }
  FR_RETURN_IF_ERROR(
      store_->SetImageDownloaded(row.id, path.string(), static_cast<int64_t>(data.size()), sha, ImageState::kVerified));
  if (options_.delete_after_verify) {
    FR_ASSIGN_OR_RETURN(Status del, DeleteFromCard(w, row.id, file));
    if (!del.ok()) store_->LogEvent("card_delete_failed", row.position, capture.id, del.error().ToString());
  }
  return OkStatus();
}

Result<Status> Downloader::DeleteFromCard(CameraWorker* w, int64_t image_id, const CardFile& file) {
  Status del = w->Post([file](Camera& c) { return c.DeleteFile(file); }).get();
  if (del.ok()) FR_RETURN_IF_ERROR(store_->SetImageCardDeleted(image_id));
  return del;
}

DownloadResult Downloader::FetchCapture(const CaptureRow& capture, const std::vector<ImageRow>& images,
                                        MonoNs file_deadline) {
  DownloadResult result;
  result.total = static_cast<int>(images.size());
  std::mutex mu;
  std::atomic<int> done{0};
  std::vector<std::function<void()>> tasks;
  std::vector<TransferSample> samples;
  auto record = [&](const std::string& flag, const std::string& error) {
    std::lock_guard lock(mu);
    if (!flag.empty()) result.flags.push_back(flag);
    if (!error.empty()) result.errors.push_back(error);
  };
  // A state the journal could not record flags the capture (the resume would not know it); never dropped.
  auto journal = [&](const Status& st, const std::string& position) {
    if (st.ok()) return;
    Logger("rigd.download")->error("{}: journal write failed: {}", position, st.error().ToString());
    record(CaptureFlag::Camera(FlagKind::kJournal, position).ToString(),
           fmt::format("{}: journal write failed: {}", position, st.error().ToString()));
  };
  // The buses in turn (each bus's first body, then each one's second, ...): every bus starts at once,
  // the busiest first (by the sizes of its bodies' last files, else by its number of bodies): a capture
  // ends with its busiest bus. Within a bus the largest file goes first, as in the bus slots.
  std::map<int, std::vector<const ImageRow*>> by_bus;
  for (const ImageRow& row : images) {
    if (row.state == ImageState::kExpected) by_bus[cameras_.at(row.camera_index)->spec().usb_bus].push_back(&row);
  }
  // A body without a last file yet counts as the mean of those with one (as 1 when none has one).
  uint64_t known_sum = 0, known = 0;
  for (const auto& [bus, rows] : by_bus) {
    for (const ImageRow* r : rows) {
      const uint64_t b = last_bytes_.at(r->camera_index).load();
      known_sum += b;
      known += b > 0;
    }
  }
  const uint64_t unknown_bytes = known ? known_sum / known : 1;
  auto expected_bytes = [&](const ImageRow* r) {
    const uint64_t b = last_bytes_.at(r->camera_index).load();
    return b ? b : unknown_bytes;
  };
  std::vector<std::pair<uint64_t, std::vector<const ImageRow*>*>> buses;  // (bus's expected bytes, its rows)
  for (auto& [bus, rows] : by_bus) {
    std::stable_sort(rows.begin(), rows.end(),
                     [&](const ImageRow* a, const ImageRow* b) { return expected_bytes(a) > expected_bytes(b); });
    uint64_t sum = 0;
    for (const ImageRow* r : rows) sum += expected_bytes(r);
    buses.push_back({sum, &rows});
  }
  std::stable_sort(buses.begin(), buses.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<const ImageRow*> order;
  for (size_t k = 0; order.size() < images.size(); ++k) {
    bool any = false;
    for (const auto& [bytes, rows] : buses) {
      if (k < rows->size()) {
        order.push_back((*rows)[k]);
        any = true;
      }
    }
    if (!any) break;
  }
  for (const ImageRow* next : order) {
    tasks.emplace_back([&, row = *next] {
      CameraWorker* w = cameras_.at(row.camera_index);
      std::string flag, error;
      if (!w->ready() && !w->quarantined()) {
        if (Status c = w->Connect(); !c.ok()) (void)Recovered(w, c.error());
      }
      if (!w->ready()) {
        // An offline or refused body is not read from (a refused one is not who we think it is); whatever it
        // wrote stays on its card.
        error = fmt::format("{}: camera {}: {}", row.position, CameraStateName(w->Snapshot().state),
                            w->Snapshot().last_error);
        journal(store_->SetImageState(row.id, ImageState::kExpected, error),
                row.position);  // resumable: the card may hold it
        record(CaptureFlag::Camera(FlagKind::kFailed, row.position).ToString(), error);
        return;
      }
      auto added = w->Post([file_deadline](Camera& c) { return c.WaitFileAdded(file_deadline); }).get();
      if (!added.ok() && Recovered(w, added.error())) {
        // Back after a reset or power cycle: the file the body wrote is on its card.
        added = w->Post([file_deadline](Camera& c) { return c.WaitFileAdded(file_deadline); }).get();
        if (added.ok() && !added->has_value()) {
          // Its FILE_ADDED event went with the hang: take the newest unclaimed file on the card.
          auto claimed = store_->ClaimedCardFiles(row.serial);
          auto files = w->Post([](Camera& c) { return c.ListFiles(); }).get();
          if (files.ok() && claimed.ok() && !files->empty()) {
            for (auto it = files->rbegin(); it != files->rend(); ++it) {
              if (std::find(claimed->begin(), claimed->end(), it->folder + "/" + it->name) == claimed->end()) {
                added = std::optional<CardFile>(*it);
                break;
              }
            }
          }
        }
      }
      // While the body owes an earlier capture its photo, the file that comes is that photo (a body writes
      // its photos in the order it takes them): it goes to its own capture, and this trigger's file is
      // waited for again.
      while (added.ok() && added->has_value()) {
        std::optional<Owed> owed = NextOwed(row.camera_index);
        if (!owed) break;
        LateFile late = AdoptLateFile(*owed, **added);
        {
          std::lock_guard lock(mu);
          result.late_files.push_back(std::move(late));
        }
        added = w->Post([file_deadline](Camera& c) { return c.WaitFileAdded(file_deadline); }).get();
      }
      // Exactly one file per body per trigger: a second one within 30 ms of the first is an extra.
      const MonoNs extra_until = NowMono() + 30 * kNsPerMs;
      if (!added.ok() || !added->has_value()) {
        if (!added.ok()) w->Note(added.error());
        // An exposed body still owes its photo: it is taken into this capture when it comes.
        const bool owes = added.ok() && row.exposure_ns != 0 && options_.late_photo_s > 0;
        error = added.ok()
                    ? fmt::format("{}: no file within {:.1f} s of the trigger (capture.file_timeout_ms){}",
                                  row.position, NsToMs(file_deadline - capture.t0_ns) / 1e3,
                                  owes ? "; it exposed, so its photo is taken into this capture when it comes" : "")
                    : fmt::format("{}: {}", row.position, added.error().ToString());
        if (added.ok()) {
          journal(store_->SetImageMissing(row.id, error, owes), row.position);
          record(CaptureFlag::Camera(FlagKind::kMissing, row.position).ToString(), error);
          if (owes) Owe(capture, row);
        } else {
          journal(store_->SetImageState(row.id, ImageState::kExpected, error),
                  row.position);  // transport failure: resumable
          record(CaptureFlag::Camera(FlagKind::kFailed, row.position).ToString(), error);
        }
        return;
      }
      CardFile file = **added;
      // The card file's name is journaled while its read is on the bus (the bus is the bottleneck, so
      // nothing waits in front of it); before it commits, a restart finds the image expected and takes
      // the same file, the oldest unclaimed one of the card.
      auto on_camera = [&, file, row] {
        journal(store_->SetImageOnCamera(row.id, file.folder, file.name), row.position);
      };
      if (stop_) {
        on_camera();
        return;  // stays on_camera, finished by Resume() on the next start
      }
      TransferSample sample{-1};
      Status st = FetchOne(capture, row, file, &flag, &sample, on_camera);
      if (!st.ok()) error = st.error().ToString();
      record(flag, error);
      if (sample.bus >= 0) {
        std::lock_guard lock(mu);
        samples.push_back(sample);
      }
      // The extra (left on the card) is looked for after the transfer, which mostly outlasts the 30 ms.
      auto extra = w->Post([extra_until](Camera& c) { return c.WaitFileAdded(extra_until); }).get();
      if (extra.ok() && extra->has_value()) {
        std::string msg = fmt::format("{}: extra file {} for one trigger (left on the card)", row.position,
                                      (*extra)->name);
        store_->LogEvent("extra_file", row.position, capture.id, msg);
        record(CaptureFlag::Camera(FlagKind::kExtra, row.position).ToString(), msg);
      }
      int n = ++done;
      if (events_) {
        events_({{"event", "download"}, {"capture", capture.id}, {"camera", row.position}, {"done", n},
                 {"total", result.total}, {"ok", st.ok()}});
      }
    });
  }
  pool_->RunAll(std::move(tasks));
  JudgeBuses(capture, samples, &result);
  auto final_rows = store_->ImagesOf(capture.id);
  if (final_rows.ok()) {
    result.verified = 0;
    for (const auto& r : *final_rows) result.verified += r.state == ImageState::kVerified;
  }
  for (const auto& e : result.errors) store_->LogEvent("download_problem", "", capture.id, e);
  return result;
}

void Downloader::Owe(const CaptureRow& capture, const ImageRow& row) {
  std::lock_guard lock(owed_mu_);
  owed_.at(row.camera_index).push_back({capture, row});
}

std::optional<Downloader::Owed> Downloader::NextOwed(int camera_index) {
  std::lock_guard lock(owed_mu_);
  auto& q = owed_.at(camera_index);
  // A photo not on the card download.late_photo_s after its exposure is not coming (the body failed to
  // write it): the next file is a later exposure's.
  const MonoNs now = NowMono();
  while (!q.empty() && now - q.front().row.exposure_ns > static_cast<MonoNs>(options_.late_photo_s * 1e9)) {
    if (Status st = store_->ClearPhotoOwed(q.front().row.id); !st.ok()) {
      Logger("rigd.download")->error("{}: journal write failed: {}", q.front().row.position, st.error().ToString());
    }
    store_->LogEvent("late_photo_given_up", q.front().row.position, q.front().capture.id,
                     fmt::format("{}: no photo {:.0f} s after its exposure (download.late_photo_s)",
                                 q.front().row.position, options_.late_photo_s));
    q.pop_front();
  }
  if (q.empty()) return std::nullopt;
  Owed o = std::move(q.front());
  q.pop_front();
  return o;
}

namespace {
// The late_file event's text: `where` says how the photo was found.
std::string LateFileMessage(const ImageRow& row, const std::string& card_name, const CaptureRow& capture,
                            const char* where, const Status& fetched) {
  return fmt::format("{}: {} came after capture {}'s download had given it up (capture.file_timeout_ms){}: {}",
                     row.position, card_name, capture.trigger_id, where,
                     fetched.ok() ? "downloaded into that capture" : "not downloaded: " + fetched.error().ToString());
}
}  // namespace

LateFile Downloader::AdoptLateFile(const Owed& owed, const CardFile& file) {
  const ImageRow& row = owed.row;
  LateFile late{owed.capture.id, row.position, file.name, false};
  Status st = store_->SetImageOnCamera(row.id, file.folder, file.name);
  std::string flag;
  if (st.ok()) st = FetchOne(owed.capture, row, file, &flag);
  late.verified = st.ok();
  const std::string msg = LateFileMessage(row, file.name, owed.capture, "", st);
  store_->LogEvent("late_file", row.position, owed.capture.id, msg);
  if (st.ok()) {
    Logger("rigd.download")->info("{}", msg);
  } else {
    Logger("rigd.download")->warn("{}", msg);
  }
  if (Status r = RefreshAfterLateFiles(owed.capture.id, {row.position}); !r.ok()) {
    Logger("rigd.download")->error("capture {}: status after a late photo: {}", owed.capture.id, r.error().ToString());
  }
  if (events_) {
    events_({{"event", "late_file"}, {"capture", owed.capture.id}, {"camera", row.position}, {"ok", st.ok()}});
  }
  return late;
}

Status Downloader::RefreshAfterLateFiles(int64_t capture_id, const std::set<std::string>& positions) {
  FR_ASSIGN_OR_RETURN(CaptureRow cap, store_->GetCapture(capture_id));
  if (cap.status == CaptureStatus::kFiring || cap.status == CaptureStatus::kDownloading) return OkStatus();
  FR_ASSIGN_OR_RETURN(auto imgs, store_->ImagesOf(capture_id));
  auto is_image_flag = [](FlagKind k) {
    return k == FlagKind::kExpected || k == FlagKind::kOnCamera || k == FlagKind::kDownloaded ||
           k == FlagKind::kMissing || k == FlagKind::kCorrupt || k == FlagKind::kFailed;
  };
  std::vector<std::string> flags;
  for (std::string& f : session::SplitFlags(cap.flags)) {
    auto parsed = session::ParseCaptureFlag(f);
    if (parsed.ok() && is_image_flag(parsed->kind) && positions.count(parsed->where)) continue;
    flags.push_back(std::move(f));
  }
  int verified = 0;
  std::vector<ImageRow> redone;
  for (const ImageRow& im : imgs) {
    verified += im.state == ImageState::kVerified;
    if (positions.count(im.position)) redone.push_back(im);
  }
  for (std::string& f : ImageFlags(redone)) flags.push_back(std::move(f));
  const CaptureStatus status = session::DeriveCaptureStatus(verified, static_cast<int>(imgs.size()), flags);
  FR_RETURN_IF_ERROR(store_->FinishCapture(capture_id, status, cap.spread_ms, session::JoinFlags(flags)));
  if (cap.expression_id == 0) return OkStatus();
  // The expression's status follows its latest take.
  FR_ASSIGN_OR_RETURN(auto exprs, store_->Expressions(cap.session_id));
  for (const ExpressionInfo& e : exprs) {
    if (e.id == cap.expression_id && e.takes == cap.take) {
      return store_->SetExpressionStatus(e.id, session::ExpressionStatusOf(status));
    }
  }
  return OkStatus();
}

Status Downloader::SweepVerifiedOffCards(const std::set<int64_t>& captures) {
  // camera index -> its verified images whose card file may still be on the card
  struct Left {
    int64_t capture_id, image_id, bytes;
    CardFile file;
  };
  std::map<int, std::vector<Left>> left;
  for (int64_t id : captures) {
    FR_ASSIGN_OR_RETURN(auto imgs, store_->ImagesOf(id));
    for (const ImageRow& im : imgs) {
      if (im.state == ImageState::kVerified && !im.card_name.empty() && !im.card_deleted) {
        left[im.camera_index].push_back({id, im.id, im.bytes, CardFile{im.card_folder, im.card_name, 0}});
      }
    }
  }
  for (const auto& [index, files] : left) {
    CameraWorker* w = cameras_.at(index);
    if (!w->ready()) (void)w->Connect();
    auto listed = w->Post([](Camera& c) { return c.ListFiles(); }).get();
    if (!listed.ok()) continue;  // the card keeps them; nothing is lost
    std::map<std::string, uint64_t> on_card;  // name -> bytes
    for (const auto& f : *listed) on_card[f.folder + "/" + f.name] = f.bytes;
    for (const Left& l : files) {
      auto it = on_card.find(l.file.folder + "/" + l.file.name);
      if (it == on_card.end()) {  // deleted before the restart could record it
        FR_RETURN_IF_ERROR(store_->SetImageCardDeleted(l.image_id));
        continue;
      }
      // The same name with another size is a later photo (a body's numbering restarted): keep it.
      if (it->second != static_cast<uint64_t>(l.bytes)) continue;
      FR_ASSIGN_OR_RETURN(Status del, DeleteFromCard(w, l.image_id, l.file));
      store_->LogEvent(del.ok() ? "card_swept" : "card_delete_failed", w->spec().position, l.capture_id,
                       del.ok()
                           ? fmt::format("{}/{}: verified before the restart, deleted now", l.file.folder, l.file.name)
                           : del.error().ToString());
    }
  }
  return OkStatus();
}

Result<std::vector<int64_t>> Downloader::Resume() {
  FR_ASSIGN_OR_RETURN(auto rows, store_->UnfinishedImages());
  // Late photos (see the header): the images a body still owes are matched with its unclaimed card files
  // in the order the photos were taken, together with the expected images of the captures cut short.
  FR_ASSIGN_OR_RETURN(auto late_rows, store_->LateFileCandidates());
  std::set<int64_t> late_ids;
  for (ImageRow& r : late_rows) {
    late_ids.insert(r.id);
    rows.push_back(std::move(r));
  }
  std::stable_sort(rows.begin(), rows.end(), [](const ImageRow& a, const ImageRow& b) {
    return a.capture_id != b.capture_id ? a.capture_id < b.capture_id : a.camera_index < b.camera_index;
  });
  std::map<int64_t, std::set<std::string>> late_done;  // finished capture -> positions whose late photo came
  std::set<int64_t> touched;
  // Also a capture whose images are all final but whose status was never written.
  FR_ASSIGN_OR_RETURN(auto open_captures, store_->UnfinishedCaptures());
  if (!rows.empty() || !open_captures.empty()) {
    Logger("rigd.download")
        ->info(
            "resuming {} unfinished image(s) and {} unfinished capture(s) from the previous run, looking for {} "
            "late photo(s)",
            rows.size() - late_ids.size(), open_captures.size(), late_ids.size());
  }
  touched.insert(open_captures.begin(), open_captures.end());
  std::map<std::string, std::vector<CardFile>> unclaimed;  // serial -> card files no image has claimed
  std::set<std::string> listed;
  for (const ImageRow& row : rows) {
    const bool late = late_ids.count(row.id) > 0;
    if (!late) touched.insert(row.capture_id);
    FR_ASSIGN_OR_RETURN(CaptureRow cap, store_->GetCapture(row.capture_id));
    CameraWorker* w = cameras_.at(row.camera_index);
    std::string flag;
    if (row.state == ImageState::kDownloaded) {
      auto sha = Sha256File(row.path);
      if (sha.ok() && *sha == row.sha256) {
        FR_RETURN_IF_ERROR(store_->SetImageState(row.id, ImageState::kVerified));
        if (options_.delete_after_verify && !row.card_name.empty()) {
          FR_ASSIGN_OR_RETURN(Status del, DeleteFromCard(w, row.id, CardFile{row.card_folder, row.card_name, 0}));
          if (!del.ok()) store_->LogEvent("card_delete_failed", row.position, row.capture_id, del.error().ToString());
        }
        continue;
      }
      FR_RETURN_IF_ERROR(
          store_->SetImageState(row.id, ImageState::kOnCamera, "resumed: copy on disk failed its checksum"));
    }
    if (!w->ready()) (void)w->Connect();
    CardFile file{row.card_folder, row.card_name, 0};
    if (row.card_name.empty()) {
      if (!listed.count(row.serial)) {
        listed.insert(row.serial);
        auto files = w->Post([](Camera& c) { return c.ListFiles(); }).get();
        FR_ASSIGN_OR_RETURN(auto claimed, store_->ClaimedCardFiles(row.serial));
        std::set<std::string> claimed_set(claimed.begin(), claimed.end());
        if (files.ok()) {
          for (const auto& f : *files) {
            if (!claimed_set.count(f.folder + "/" + f.name)) unclaimed[row.serial].push_back(f);
          }
        }
      }
      auto& q = unclaimed[row.serial];
      if (q.empty()) {
        if (late) {
          // A body writes its card whatever the host does: a photo not there by the time rigd is back is
          // not coming, and the body's next file is a later exposure's.
          FR_RETURN_IF_ERROR(store_->ClearPhotoOwed(row.id));
          store_->LogEvent("late_photo_given_up", row.position, row.capture_id,
                           fmt::format("{}: its photo was not on the card at the restart", row.position));
          continue;
        }
        FR_RETURN_IF_ERROR(
            store_->SetImageState(row.id, ImageState::kMissing, "resumed: no unclaimed file on the card"));
        continue;
      }
      file = q.front();
      q.erase(q.begin());
      FR_RETURN_IF_ERROR(store_->SetImageOnCamera(row.id, file.folder, file.name));
    }
    Status st = FetchOne(cap, row, file, &flag);
    if (!st.ok()) Logger("rigd.download")->warn("resume: {}", st.error().ToString());
    if (late) {
      store_->LogEvent("late_file", row.position, row.capture_id,
                       LateFileMessage(row, file.name, cap, ", found on the card at restart", st));
      if (cap.status == CaptureStatus::kFiring || cap.status == CaptureStatus::kDownloading) {
        touched.insert(row.capture_id);
      } else {
        late_done[row.capture_id].insert(row.position);
      }
    }
  }
  for (const auto& [id, positions] : late_done) FR_RETURN_IF_ERROR(RefreshAfterLateFiles(id, positions));
  if (options_.delete_after_verify) FR_RETURN_IF_ERROR(SweepVerifiedOffCards(touched));
  // Re-derive each touched capture's status.
  for (int64_t id : touched) {
    FR_ASSIGN_OR_RETURN(auto imgs, store_->ImagesOf(id));
    FR_ASSIGN_OR_RETURN(CaptureRow cap, store_->GetCapture(id));
    // The trigger's verdict was stored with the fired capture, before the download: it stands whatever
    // the images did. A capture still `firing` died before it had one: its timing is unknown.
    std::vector<std::string> flags;
    if (cap.status == CaptureStatus::kFiring) flags.push_back(CaptureFlag::Capture(FlagKind::kInterrupted).ToString());
    for (std::string& f : session::SplitFlags(cap.timing_flags)) flags.push_back(std::move(f));
    if (cap.spread_ms < 0) flags.push_back(CaptureFlag::Capture(FlagKind::kSpreadUnmeasured).ToString());
    for (std::string& f : ImageFlags(imgs)) flags.push_back(std::move(f));
    int verified = 0;
    for (const ImageRow& im : imgs) verified += im.state == ImageState::kVerified;
    const CaptureStatus status = session::DeriveCaptureStatus(verified, static_cast<int>(imgs.size()), flags);
    FR_RETURN_IF_ERROR(store_->FinishCapture(id, status, cap.spread_ms, session::JoinFlags(flags)));
    store_->LogEvent("resumed", "", id, fmt::format("capture {} resumed after restart", cap.trigger_id));
  }
  for (const auto& [id, positions] : late_done) touched.insert(id);
  return std::vector<int64_t>(touched.begin(), touched.end());
}

}  // namespace facerig::rigd
