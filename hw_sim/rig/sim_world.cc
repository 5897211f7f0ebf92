#include "hw_sim/rig/sim_world.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <system_error>

#include "common/base/log.h"
#include "common/fs/atomic_file.h"
#include "common/rig/rig_spec.h"

namespace facerig::sim {
namespace fs = std::filesystem;

namespace {
constexpr const char* kDcim = "/DCIM/100CANON";

std::chrono::steady_clock::time_point ToSteady(MonoNs t) {
  // libstdc++'s steady_clock is CLOCK_MONOTONIC, the clock MonoNs counts.
  return std::chrono::steady_clock::time_point(std::chrono::nanoseconds(t));
}

std::string ExifTimeNow() {
  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y:%m:%d %H:%M:%S", &tm);
  return buf;
}

int FileNumber(const std::string& name) {
  // IMG_0042.JPG -> 42
  if (name.size() < 8 || name.rfind("IMG_", 0) != 0) return -1;
  try {
    return std::stoi(name.substr(4, name.find('.') - 4));
  } catch (...) {
    return -1;
  }
}
}  // namespace

struct SimWorld::Body {
  CameraSpec spec;
  CameraModel model;
  double offset_ms = 0;
  bool focus_held = false;
  MonoNs last_awake_ns = 0;
  int64_t shutter_count = 0;  // also the last file number on the card
  std::deque<CardFile> added;  // FILE_ADDED events not yet taken
  std::map<std::string, std::string> settings;
  uint64_t card_used_bytes = 0;
  bool mirror_up = false;  // mirror lock-up: raised by a release press, lowered by the exposure
  std::map<DriveMode, ShutterTiming> timing;  // per drive mode, from the options (fixed at start)
  int64_t usb_resets = 0, usb_power_cycles = 0;  // what the host did to it (tests)
};

DriveMode SimWorld::ModeLocked(const Body& b) const {
  auto on = [&](const char* key) {
    auto it = b.settings.find(key);
    return it != b.settings.end() && it->second == "1";
  };
  if (on("viewfinder")) return DriveMode::kLiveView;
  if (on("mirrorlockup")) return DriveMode::kMirrorLockup;
  return DriveMode::kViewfinder;
}

ShutterTiming SimWorld::TimingLocked(const Body& b) const { return b.timing.at(ModeLocked(b)); }

SimWorld::SimWorld(const RigSpec& rig, const SimOptions& options, const fs::path& state_dir,
                   std::unique_ptr<ImageSource> images)
    : rig_(rig),
      options_(options),
      card_root_(fs::path(options.card_dir).is_absolute() ? fs::path(options.card_dir) : state_dir / options.card_dir),
      images_(std::move(images)),
      rng_(options.seed * 0x9E3779B97F4A7C15ull + 17) {
  std::mt19937_64 unit_rng(options.seed);
  std::uniform_real_distribution<double> unit(-options.unit_lag_spread_ms, options.unit_lag_spread_ms);
  MonoNs now = NowMono();
  for (const CameraSpec& c : rig_.cameras) {
    auto b = std::make_unique<Body>();
    b->spec = c;
    b->model = rig_.ModelOf(c);
    b->offset_ms = unit(unit_rng);
    for (DriveMode m : {DriveMode::kViewfinder, DriveMode::kMirrorLockup, DriveMode::kLiveView}) {
      b->timing[m] = options_.TimingOf(b->model.name, b->model.nominal_lag_ms, m);
    }
    b->last_awake_ns = now;
    b->settings = {{"iso", "100"},
                   {"shutterspeed", "1/125"},
                   {"aperture", "8"},
                   {"whitebalance", "Daylight"},
                   {"imageformat", "Large Fine JPEG"},
                   {"viewfinder", "0"},     // libgphoto2's EOS live-view switch
                   {"mirrorlockup", "0"}};  // mirror lock-up (a custom function on Canon bodies)
    buses_[c.usb_bus];
    // A card keeps its files across daemon restarts; the shutter count continues after the last file.
    fs::path dir = card_root_ / c.serial / std::string(kDcim).substr(1);
    std::error_code ec;
    fs::create_directories(dir, ec);
    for (const auto& e : fs::directory_iterator(dir, ec)) {
      if (!e.is_regular_file()) continue;
      int n = FileNumber(e.path().filename().string());
      if (n < 0) continue;
      b->shutter_count = std::max<int64_t>(b->shutter_count, n);
      b->card_used_bytes += e.file_size();
    }
    bodies_.push_back(std::move(b));
  }
  for (const Fault& f : options_.faults) (void)Inject(f);
  thread_ = std::thread([this] { EventLoop(); });
  writer_ = std::thread([this] { WriterLoop(); });
}

void SimWorld::WriterLoop() {
  std::unique_lock lock(write_mu_);
  while (true) {
    write_cv_.wait(lock, [&] { return writer_stop_ || !writes_.empty(); });
    if (writes_.empty()) return;
    Timed ev = std::move(writes_.front());
    writes_.pop_front();
    lock.unlock();
    WriteFileNow(std::move(ev));
    lock.lock();
  }
}

SimWorld::~SimWorld() {
  {
    std::lock_guard lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
  {
    std::lock_guard lock(write_mu_);
    writer_stop_ = true;
  }
  write_cv_.notify_all();
  writer_.join();  // pending card writes finish: a body finishes writing its card
}

void SimWorld::SetScene(const Scene& scene) {
  std::lock_guard lock(mu_);
  scene_ = scene;
}

int SimWorld::Resolve(const std::string& who) const {
  for (size_t i = 0; i < rig_.cameras.size(); ++i) {
    if (rig_.cameras[i].serial == who || rig_.cameras[i].position == who) return static_cast<int>(i);
  }
  return -1;
}

Status SimWorld::Inject(const Fault& fault) {
  if (fault.kind != FaultKind::kHostDiskFull && Resolve(fault.camera) < 0) {
    return MakeError(ErrorCode::kNotFound, fmt::format("no sim camera '{}'", fault.camera));
  }
  std::lock_guard lock(mu_);
  faults_.push_back(fault);
  Logger("hw_sim")->warn("fault injected: {} {}", FaultKindName(fault.kind), fault.camera);
  return OkStatus();
}

void SimWorld::ClearFaults() {
  std::lock_guard lock(mu_);
  faults_.clear();
}

std::vector<Fault> SimWorld::ActiveFaults() const {
  std::lock_guard lock(mu_);
  return faults_;
}

bool SimWorld::HostDiskFull() const {
  std::lock_guard lock(mu_);
  for (const Fault& f : faults_) {
    if (f.kind == FaultKind::kHostDiskFull) return true;
  }
  return false;
}

Fault* SimWorld::FindFault(FaultKind kind, int camera) {
  for (Fault& f : faults_) {
    if (f.kind == kind && Resolve(f.camera) == camera) return &f;
  }
  return nullptr;
}

void SimWorld::SetFocus(int camera, bool held, MonoNs now) {
  std::lock_guard lock(mu_);
  Body& b = body(camera);
  b.focus_held = held;
  b.last_awake_ns = now;
}

void SimWorld::PushRing(int camera, MonoNs now) {
  // Called from the real-time fire thread: no locks at all (a preempted lock holder would delay the
  // next release line). A single-producer ring hands the pulse to the event thread.
  size_t head = ring_head_.load(std::memory_order_relaxed);
  if (head - ring_tail_.load(std::memory_order_acquire) >= kRingSize) {
    ring_overflow_.fetch_add(1, std::memory_order_relaxed);  // cannot happen with 68 bodies per plan
    return;
  }
  ring_[head % kRingSize] = {camera, now};
  ring_head_.store(head + 1, std::memory_order_release);
  cv_.notify_all();
}

void SimWorld::Release(int camera, MonoNs now) { PushRing(camera, now); }

void SimWorld::Strobe(MonoNs now) { PushRing(kStrobeLine, now); }

void SimWorld::DrainReleasesLocked() {
  size_t tail = ring_tail_.load(std::memory_order_relaxed);
  size_t head = ring_head_.load(std::memory_order_acquire);
  for (; tail != head; ++tail) {
    auto [camera, t] = ring_[tail % kRingSize];
    if (camera == kStrobeLine) {
      strobes_.push_back(t);
      while (strobes_.size() > 1 && strobes_.front() < t - 10 * kNsPerS) strobes_.pop_front();
    } else {
      ExposeLocked(camera, t);
    }
  }
  ring_tail_.store(tail, std::memory_order_release);
}

void SimWorld::LightLocked(Timed& ev) {
  const MonoNs flash = MsToNs(options_.flash_duration_ms);
  bool strobe_rig = false;
  double lit = 0;
  MonoNs lit_at = ev.open_ns;
  for (MonoNs s : strobes_) {
    if (std::llabs(s - ev.open_ns) < kNsPerS) strobe_rig = true;
    // The part of the flash [s, s + flash) the open shutter [open, close) saw.
    MonoNs a = std::max(s, ev.open_ns), b = std::min(s + flash, ev.close_ns);
    if (b > a) {
      double f = static_cast<double>(b - a) / static_cast<double>(flash);
      if (f > lit) lit = f, lit_at = s;
    }
  }
  ev.shot.exposure_ns = strobe_rig && lit > 0 ? lit_at : ev.open_ns;
  ev.shot.light = strobe_rig ? std::min(1.0, options_.ambient_light + lit) : 1.0;
}

bool SimWorld::ReleasesPending() const {
  return ring_head_.load(std::memory_order_acquire) != ring_tail_.load(std::memory_order_relaxed);
}

void SimWorld::ExposeLocked(int camera, MonoNs release_ns) {
  Body& b = body(camera);
  if (FindFault(FaultKind::kDisconnect, camera)) return;  // no power, no exposure
  if (Fault* f = FindFault(FaultKind::kMissedTrigger, camera)) {
    if (--f->count <= 0) std::erase_if(faults_, [&](const Fault& x) { return &x == f; });
    return;
  }
  const double capacity = options_.card_mb * 1e6;
  if (FindFault(FaultKind::kCardFull, camera) || b.card_used_bytes + b.model.jpeg_mb * 1e6 * options_.image_scale *
                                                                          options_.image_scale > capacity) {
    return;  // "card full": the body refuses to release
  }
  bool asleep = !b.focus_held &&
                (release_ns - b.last_awake_ns) > static_cast<MonoNs>(options_.sleep_after_s * 1e9);
  b.last_awake_ns = release_ns;
  const DriveMode mode = ModeLocked(b);
  if (mode == DriveMode::kMirrorLockup && !b.mirror_up) {
    b.mirror_up = true;  // this press only raises the mirror
    return;
  }
  b.mirror_up = false;
  const ShutterTiming timing = TimingLocked(b);
  std::normal_distribution<double> jitter(0, timing.jitter_ms);
  double shift_ms = 0;
  if (const Fault* f = FindFault(FaultKind::kLagShift, camera)) shift_ms = f->shift_ms;
  double lag_ms = timing.lag_ms + b.offset_ms + shift_ms + (timing.jitter_ms > 0 ? jitter(rng_) : 0) +
                  (asleep ? options_.sleep_extra_ms : 0);
  Timed ev{release_ns + MsToNs(lag_ms), 0, camera, {}};
  events_.push(std::move(ev));
  cv_.notify_all();
}

void SimWorld::EventLoop() {
  std::unique_lock lock(mu_);
  while (!stop_) {
    DrainReleasesLocked();
    // Release() notifies without mu_, so a wake-up can slip between the check and the wait: wait at
    // most 1 ms at a time (a pulse's exposure is always >= 40 ms after it, so nothing is late).
    MonoNs cap = NowMono() + kNsPerMs;
    if (events_.empty() || NowMono() < events_.top().t) {
      MonoNs until = events_.empty() ? cap : std::min(cap, events_.top().t);
      cv_.wait_until(lock, ToSteady(until), [&] { return stop_ || ReleasesPending(); });
      continue;
    }
    Timed ev = events_.top();
    events_.pop();
    Body& b = body(ev.camera);
    if (ev.kind == 0) {
      ++exposures_;
      feedback_.push_back({ev.camera, ev.t});
      fb_cv_.notify_all();
      Shot& s = ev.shot;
      s.camera = ev.camera;
      s.serial = b.spec.serial;
      s.model = b.model.name;
      s.position = b.spec.position;
      s.width_px = std::max(16, static_cast<int>(std::lround(b.model.width_px * options_.image_scale)));
      s.height_px = std::max(16, static_cast<int>(std::lround(b.model.height_px * options_.image_scale)));
      s.target_bytes = static_cast<size_t>(b.model.jpeg_mb * 1e6 * options_.image_scale * options_.image_scale);
      s.shot_number = ++b.shutter_count;
      s.exposure_ns = ev.t;
      s.wall_time = ExifTimeNow();
      s.scene = scene_;
      auto shutter_s = ShutterSpeedSeconds(b.settings["shutterspeed"]);
      MonoNs close = ev.t + static_cast<MonoNs>(shutter_s.value_or(1.0 / 125) * 1e9);
      // A slow card (or one the body is still flushing a burst to) delays the file, not the exposure.
      double write_ms = options_.write_ms;
      if (Fault* f = FindFault(FaultKind::kSlowCard, ev.camera)) {
        write_ms += f->delay_ms;
        if (--f->count <= 0) std::erase_if(faults_, [&](const Fault& x) { return &x == f; });
      }
      events_.push(Timed{close + MsToNs(write_ms), 1, ev.camera, s, ev.t, close});
    } else {
      LightLocked(ev);
      // Images are made on the writer thread: a slow render must not delay X-sync edges.
      {
        std::lock_guard wl(write_mu_);
        writes_.push_back(std::move(ev));
      }
      write_cv_.notify_one();
    }
  }
}

void SimWorld::WriteFileNow(Timed ev) {
  auto jpeg = images_->Capture(ev.shot);
  if (!jpeg.ok()) {
    Logger("hw_sim")->error("camera {}: image source failed: {}", ev.shot.position, jpeg.error().ToString());
    return;
  }
  std::string data = std::move(jpeg).value();
  {
    std::lock_guard lock(mu_);
    if (Fault* f = FindFault(FaultKind::kCorruptFile, ev.camera)) {
      data.resize(data.size() / 2);  // a torn write: the body lost power or the card failed
      if (--f->count <= 0) std::erase_if(faults_, [&](const Fault& x) { return &x == f; });
    }
  }
  CardFile cf{kDcim, fmt::format("IMG_{:04d}.JPG", ev.shot.shot_number % 10000), data.size()};
  fs::path path = CardPath(ev.camera) / cf.name;
  // The card is a folder; write-then-rename so a listing never shows a partial file.
  fs::path tmp = path;
  tmp += ".part";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(data.data(), static_cast<std::streamsize>(data.size()));
    if (!out) {
      Logger("hw_sim")->error("camera {}: cannot write card file {}", ev.shot.position, path.string());
      return;
    }
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  {
    // The sim's own record of every photo it put on a card, with its shutter's opening (the X-sync
    // edge): a test tells a photo rigd lost from one the in-process bodies never wrote (WrittenLogPath).
    std::ofstream log(WrittenLogPath(ev.camera), std::ios::app);
    log << ev.open_ns << ' ' << cf.name << '\n';
  }
  std::lock_guard lock(mu_);
  Body& b = body(ev.camera);
  b.card_used_bytes += data.size();
  b.added.push_back(cf);
  file_cv_.notify_all();
}

bool SimWorld::WaitExposure(ExposureEvent* event, MonoNs deadline) {
  std::unique_lock lock(mu_);
  if (!fb_cv_.wait_until(lock, ToSteady(deadline), [&] { return !feedback_.empty() || stop_; })) return false;
  if (feedback_.empty()) return false;
  *event = feedback_.front();
  feedback_.pop_front();
  return true;
}

Status SimWorld::UsbGate(int camera) {
  bool hung = false;
  {
    std::lock_guard lock(mu_);
    if (camera < 0 || camera >= num_cameras()) return MakeError(ErrorCode::kNotFound, "no such sim camera");
    if (FindFault(FaultKind::kDisconnect, camera)) {
      return MakeError(ErrorCode::kUnavailable,
                       fmt::format("no device answers on {} (disconnected)", rig_.cameras[camera].usb_port));
    }
    hung = FindFault(FaultKind::kHang, camera) != nullptr;
  }
  if (hung) {
    SleepUntilMono(NowMono() + MsToNs(options_.usb_timeout_ms));
    return MakeError(ErrorCode::kTimeout, fmt::format("device on {} did not answer within {} ms (hung)",
                                                      rig_.cameras[camera].usb_port, options_.usb_timeout_ms));
  }
  return OkStatus();
}

Result<BodyStatus> SimWorld::GetStatus(int camera) {
  FR_RETURN_IF_ERROR(UsbGate(camera));
  std::lock_guard lock(mu_);
  Body& b = body(camera);
  BodyStatus s;
  s.serial = b.spec.serial;
  if (FindFault(FaultKind::kWrongSerial, camera)) s.serial = "99" + b.spec.serial.substr(2);
  s.model = b.model.name;
  s.battery_percent = options_.battery_percent - 0.001 * static_cast<double>(b.shutter_count % 1000);
  s.card_capacity_mb = options_.card_mb;
  s.card_free_mb = FindFault(FaultKind::kCardFull, camera)
                       ? 0
                       : std::max(0.0, options_.card_mb - static_cast<double>(b.card_used_bytes) / 1e6);
  s.settings = b.settings;
  return s;
}

Status SimWorld::SetSetting(int camera, const std::string& key, const std::string& value) {
  FR_RETURN_IF_ERROR(UsbGate(camera));
  std::lock_guard lock(mu_);
  Body& b = body(camera);
  if (!b.settings.count(key)) return MakeError(ErrorCode::kNotFound, fmt::format("no setting '{}'", key));
  b.settings[key] = value;
  return OkStatus();
}

Status SimWorld::TriggerCapture(int camera) {
  FR_RETURN_IF_ERROR(UsbGate(camera));
  std::lock_guard lock(mu_);
  // A PTP remote release costs USB round trips and firmware time before the shutter sequence starts;
  // that latency varies from shot to shot, which is why "usb" triggering cannot reach GPIO's sync.
  std::uniform_real_distribution<double> latency(options_.usb_release_min_ms, options_.usb_release_max_ms);
  ExposeLocked(camera, NowMono() + MsToNs(latency(rng_)));
  return OkStatus();
}

Result<std::vector<CardFile>> SimWorld::ListFiles(int camera) {
  FR_RETURN_IF_ERROR(UsbGate(camera));
  std::vector<CardFile> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(CardPath(camera), ec)) {
    std::string name = e.path().filename().string();
    if (!e.is_regular_file() || FileNumber(name) < 0 || name.ends_with(".part")) continue;
    out.push_back({kDcim, name, static_cast<uint64_t>(e.file_size())});
  }
  std::sort(out.begin(), out.end(), [](const CardFile& a, const CardFile& b) { return a.name < b.name; });
  return out;
}

Result<std::optional<CardFile>> SimWorld::WaitFileAdded(int camera, MonoNs deadline) {
  FR_RETURN_IF_ERROR(UsbGate(camera));
  std::unique_lock lock(mu_);
  Body& b = body(camera);
  if (!file_cv_.wait_until(lock, ToSteady(deadline), [&] { return !b.added.empty() || stop_; }) ||
      b.added.empty()) {
    return std::optional<CardFile>();
  }
  CardFile f = b.added.front();
  b.added.pop_front();
  return std::optional<CardFile>(f);
}

double SimWorld::BusBandwidthBytesPerNs(int bus) {
  double factor = 1;
  for (const Fault& f : faults_) {
    int cam = Resolve(f.camera);
    if (f.kind == FaultKind::kSlowBus && cam >= 0 && rig_.cameras[cam].usb_bus == bus) factor = std::min(factor, f.factor);
  }
  return options_.bus_mb_per_s * 1e6 * factor / 1e9;
}

Result<std::string> SimWorld::ReadFile(int camera, const CardFile& file) {
  std::string data;
  FR_RETURN_IF_ERROR(ReadFileTo(camera, file, [&data](std::string_view piece) {
    data.append(piece);
    return OkStatus();
  }));
  return data;
}

Status SimWorld::ReadFileTo(int camera, const CardFile& file, const std::function<Status(std::string_view)>& sink) {
  FR_RETURN_IF_ERROR(UsbGate(camera));
  if (file.name.find('/') != std::string::npos || file.name.find("..") != std::string::npos) {
    return MakeError(ErrorCode::kInvalidArgument, "bad card file name");
  }
  std::ifstream in(CardPath(camera) / file.name, std::ios::binary | std::ios::ate);
  if (!in) return MakeError(ErrorCode::kNotFound, fmt::format("no file {} on the card", file.name));
  const size_t size = static_cast<size_t>(in.tellg());
  in.seekg(0);
  // Transfer in 256 KiB chunks, each reserving its time on the shared bus; the body streams from its
  // card as it sends (a chunk is read from the card file within its own bus time).
  const int bus = rig_.cameras[camera].usb_bus;
  constexpr size_t kChunk = 256 * 1024;
  std::string chunk;
  for (size_t off = 0; off < size; off += kChunk) {
    size_t n = std::min(kChunk, size - off);
    MonoNs done;
    {
      std::lock_guard lock(mu_);
      Bus& b = buses_[bus];
      MonoNs start = std::max(NowMono(), b.next_free);
      done = start + static_cast<MonoNs>(static_cast<double>(n) / BusBandwidthBytesPerNs(bus));
      b.next_free = done;
      if (b.activity.bytes == 0) b.activity.first_start = start;
      b.activity.busy_ns += done - start;
      b.activity.last_end = done;
      b.activity.bytes += n;
    }
    chunk.resize(n);
    if (!in.read(chunk.data(), static_cast<std::streamsize>(n))) {
      return MakeError(ErrorCode::kIo, fmt::format("card file {} ended early", file.name));
    }
    SleepUntilMono(done);
    FR_RETURN_IF_ERROR(UsbGate(camera));  // a body can vanish mid-transfer
    FR_RETURN_IF_ERROR(sink(chunk));
  }
  return OkStatus();
}

SimWorld::BusActivity SimWorld::BusActivityOf(int bus) const {
  std::lock_guard lock(mu_);
  auto it = buses_.find(bus);
  return it == buses_.end() ? BusActivity{} : it->second.activity;
}

void SimWorld::ResetBusActivity() {
  std::lock_guard lock(mu_);
  for (auto& [id, b] : buses_) b.activity = {};
}

Status SimWorld::DeleteFile(int camera, const CardFile& file) {
  FR_RETURN_IF_ERROR(UsbGate(camera));
  if (file.name.find('/') != std::string::npos || file.name.find("..") != std::string::npos) {
    return MakeError(ErrorCode::kInvalidArgument, "bad card file name");
  }
  std::error_code ec;
  fs::path p = CardPath(camera) / file.name;
  uint64_t size = fs::file_size(p, ec);
  if (ec || !fs::remove(p, ec)) return MakeError(ErrorCode::kNotFound, fmt::format("no file {} on the card", file.name));
  std::lock_guard lock(mu_);
  Body& b = body(camera);
  b.card_used_bytes -= std::min(b.card_used_bytes, size);
  return OkStatus();
}

Status SimWorld::UsbReset(int camera) {
  std::lock_guard lock(mu_);
  if (camera < 0 || camera >= num_cameras()) return MakeError(ErrorCode::kNotFound, "no such sim camera");
  ++body(camera).usb_resets;
  if (FindFault(FaultKind::kDisconnect, camera)) {
    return MakeError(ErrorCode::kUnavailable, fmt::format("no device on {} to reset", rig_.cameras[camera].usb_port));
  }
  std::erase_if(faults_, [&](const Fault& f) {
    return f.kind == FaultKind::kHang && f.cure == Cure::kReset && Resolve(f.camera) == camera;
  });
  return OkStatus();
}

Status SimWorld::UsbPowerCycle(int camera) {
  std::lock_guard lock(mu_);
  if (camera < 0 || camera >= num_cameras()) return MakeError(ErrorCode::kNotFound, "no such sim camera");
  ++body(camera).usb_power_cycles;
  std::erase_if(faults_, [&](const Fault& f) {
    return f.kind == FaultKind::kHang && f.cure != Cure::kNone && Resolve(f.camera) == camera;
  });
  body(camera).focus_held = false;  // rebooted
  body(camera).mirror_up = false;
  return OkStatus();
}

int64_t SimWorld::UsbResets(int camera) const {
  std::lock_guard lock(mu_);
  return bodies_.at(camera)->usb_resets;
}

int64_t SimWorld::UsbPowerCycles(int camera) const {
  std::lock_guard lock(mu_);
  return bodies_.at(camera)->usb_power_cycles;
}

double SimWorld::TrueLagMs(int camera) const {
  std::lock_guard lock(mu_);
  const Body& b = *bodies_.at(camera);
  double shift_ms = 0;
  for (const Fault& f : faults_) {
    if (f.kind == FaultKind::kLagShift && Resolve(f.camera) == camera) shift_ms = f.shift_ms;
  }
  return TimingLocked(b).lag_ms + b.offset_ms + shift_ms;
}

double SimWorld::TrueJitterMs(int camera) const {
  std::lock_guard lock(mu_);
  return TimingLocked(*bodies_.at(camera)).jitter_ms;
}

DriveMode SimWorld::TrueDriveMode(int camera) const {
  std::lock_guard lock(mu_);
  return ModeLocked(*bodies_.at(camera));
}

fs::path SimWorld::CardPath(int camera) const {
  return card_root_ / rig_.cameras.at(camera).serial / std::string(kDcim).substr(1);
}

fs::path SimWorld::WrittenLogPath(int camera) const {
  return card_root_ / rig_.cameras.at(camera).serial / "written.log";
}

int64_t SimWorld::ExposuresEmitted() const {
  std::lock_guard lock(mu_);
  return exposures_;
}

}  // namespace facerig::sim
