// One thread per body, owning its Camera (libgphoto2 wants each Camera used from one thread), with an
// explicit state machine:
//
//   kOffline --Connect() ok, serial matches--> kReady --call fails unavailable/timeout--> kOffline
//   kOffline --Connect() serial differs-----> kRefused (stays until a Connect() finds the right body)
//   any      --Quarantine() (the USB recovery ladder gave up)--> kQuarantined (not used until a
//                                                              Connect() finds it answering again)
//
// Work is posted as closures and runs in order on the worker's thread.
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <future>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <type_traits>

#include "rigd/camera/camera.h"

namespace facerig::rigd {

enum class CameraState { kOffline, kReady, kRefused, kQuarantined };
const char* CameraStateName(CameraState s);

struct CameraSnapshot {
  CameraSpec spec;
  CameraState state = CameraState::kOffline;
  CameraIdentity identity;
  std::optional<CameraStatus> status;  // last successful GetStatus
  std::string last_error;
};

class CameraWorker {
 public:
  CameraWorker(CameraSpec spec, std::unique_ptr<Camera> camera, bool verify_serial);
  ~CameraWorker();
  CameraWorker(const CameraWorker&) = delete;
  CameraWorker& operator=(const CameraWorker&) = delete;

  const CameraSpec& spec() const { return spec_; }

  // Runs `fn(Camera&)` on the worker thread.
  template <typename F>
  auto Post(F&& fn) -> std::future<std::invoke_result_t<F, Camera&>> {
    using R = std::invoke_result_t<F, Camera&>;
    auto task = std::make_shared<std::packaged_task<R()>>([this, f = std::forward<F>(fn)]() mutable {
      return f(*camera_);
    });
    auto fut = task->get_future();
    Enqueue([task] { (*task)(); });
    return fut;
  }

  // Opens the body and checks its serial (blocking). kFailedPrecondition when it answers with another.
  Status Connect();
  // Refreshes the status (battery, card, settings) (blocking).
  Result<CameraStatus> RefreshStatus();
  // Records the outcome of a call made through Post: unavailable/timeout errors take the body offline.
  void Note(const Status& outcome);
  // Takes the body out of use (the recovery ladder failed); `why` is its last error.
  void Quarantine(const std::string& why);
  bool quarantined() const;
  // The body is on another port now (re-enumerated after a power cycle): closes it; the next Connect()
  // opens the new port.
  void MovePort(const std::string& port);

  CameraSnapshot Snapshot() const;
  bool ready() const;

 private:
  void Enqueue(std::function<void()> job);
  void Loop();

  CameraSpec spec_;
  std::unique_ptr<Camera> camera_;
  bool verify_serial_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> jobs_;
  bool stop_ = false;
  CameraSnapshot snap_;
  std::thread thread_;
};

}  // namespace facerig::rigd
