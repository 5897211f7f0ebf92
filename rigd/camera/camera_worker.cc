#include "rigd/camera/camera_worker.h"

#include <fmt/format.h>

#include "common/base/log.h"

namespace facerig::rigd {

const char* CameraStateName(CameraState s) {
  switch (s) {
    case CameraState::kOffline: return "offline";
    case CameraState::kReady: return "ready";
    case CameraState::kRefused: return "refused";
    case CameraState::kQuarantined: return "quarantined";
  }
  return "?";
}

CameraWorker::CameraWorker(CameraSpec spec, std::unique_ptr<Camera> camera, bool verify_serial)
    : spec_(std::move(spec)), camera_(std::move(camera)), verify_serial_(verify_serial) {
  snap_.spec = spec_;
  thread_ = std::thread([this] { Loop(); });
}

CameraWorker::~CameraWorker() {
  {
    std::lock_guard lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
  camera_->Close();
}

void CameraWorker::Enqueue(std::function<void()> job) {
  {
    std::lock_guard lock(mu_);
    jobs_.push_back(std::move(job));
  }
  cv_.notify_one();
}

void CameraWorker::Loop() {
  std::unique_lock lock(mu_);
  while (true) {
    cv_.wait(lock, [&] { return stop_ || !jobs_.empty(); });
    if (jobs_.empty()) return;  // stop_ and drained
    auto job = std::move(jobs_.front());
    jobs_.pop_front();
    lock.unlock();
    job();
    lock.lock();
  }
}

Status CameraWorker::Connect() {
  auto id = Post([](Camera& c) { return c.Open(); }).get();
  std::unique_lock lock(mu_);
  Status refused;
  if (!id.ok()) {
    if (snap_.state != CameraState::kQuarantined) snap_.state = CameraState::kOffline;
    snap_.last_error = id.error().ToString();
    return id.error().WithContext(fmt::format("camera {} ({})", spec_.position, spec_.serial));
  }
  snap_.identity = *id;
  if (verify_serial_ && id->serial != spec_.serial) {
    snap_.state = CameraState::kRefused;
    snap_.last_error = id->serial.empty()
                           ? fmt::format("the body on {} reports no serial number; expected {}", spec_.usb_port,
                                         spec_.serial)
                           : fmt::format("the body on {} answers with serial {}, expected {}: swapped cable or "
                                         "wrong rig.json entry",
                                         spec_.usb_port, id->serial, spec_.serial);
    Logger("rigd.camera")->error("camera {}: refused: {}", spec_.position, snap_.last_error);
    refused = MakeError(ErrorCode::kFailedPrecondition, fmt::format("camera {}: {}", spec_.position, snap_.last_error));
  } else {
    snap_.state = CameraState::kReady;
    snap_.last_error.clear();
    return OkStatus();
  }
  lock.unlock();
  Post([](Camera& c) {
    c.Close();
    return 0;
  }).wait();
  return refused;
}
Result<CameraStatus> CameraWorker::RefreshStatus() {
  if (!ready()) {
    if (Status st = Connect(); !st.ok()) return st.error();
  }
  auto s = Post([](Camera& c) { return c.GetStatus(); }).get();
  std::lock_guard lock(mu_);
  if (s.ok()) {
    snap_.status = *s;
  } else {
    if (IsTransportError(s.error())) {
      snap_.state = CameraState::kOffline;
    }
    snap_.last_error = s.error().ToString();
  }
  return s;
}

void CameraWorker::Note(const Status& outcome) {
  if (outcome.ok()) return;
  std::lock_guard lock(mu_);
  snap_.last_error = outcome.error().ToString();
  if (IsTransportError(outcome.error()) && snap_.state != CameraState::kQuarantined) {
    snap_.state = CameraState::kOffline;
  }
}

void CameraWorker::Quarantine(const std::string& why) {
  std::lock_guard lock(mu_);
  snap_.state = CameraState::kQuarantined;
  snap_.last_error = why;
}

bool CameraWorker::quarantined() const {
  std::lock_guard lock(mu_);
  return snap_.state == CameraState::kQuarantined;
}

void CameraWorker::MovePort(const std::string& port) {
  Post([port](Camera& c) {
    c.Close();
    c.SetPort(port);
    return 0;
  }).wait();
  std::lock_guard lock(mu_);
  snap_.spec.usb_port = port;
  if (snap_.state == CameraState::kReady) snap_.state = CameraState::kOffline;
}

CameraSnapshot CameraWorker::Snapshot() const {
  std::lock_guard lock(mu_);
  return snap_;
}

bool CameraWorker::ready() const {
  std::lock_guard lock(mu_);
  return snap_.state == CameraState::kReady;
}

}  // namespace facerig::rigd
