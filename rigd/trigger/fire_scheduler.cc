#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>

#include <algorithm>
#include <condition_variable>
#include <cstring>
#include <functional>
#include <mutex>
#include <numeric>
#include <thread>

#include "common/base/log.h"
#include "rigd/trigger/trigger.h"

namespace facerig::rigd {

constexpr MonoNs kGroupNs = 20 * kNsPerUs;
constexpr MonoNs kMinLeadNs = 2 * kNsPerMs;
// Busy-wait for the last 50 ms before each deadline, i.e. through a whole plan (max lag spread ~40 ms):
// timer wake-ups of even a SCHED_FIFO thread were seen 2+ ms late on this project's 2-core VMs under
// load, while a spinning RT thread is not rescheduled. Costs one core for <= ~100 ms per capture.
constexpr MonoNs kSpinNs = 50 * kNsPerMs;

bool LockMemory() {
  pthread_attr_t attr;
  if (pthread_attr_init(&attr) == 0) {
    if (pthread_attr_setstacksize(&attr, kLockedThreadStackBytes) != 0 || pthread_setattr_default_np(&attr) != 0) {
      Logger("rigd.trigger")->warn("could not shrink the default thread stack; locked stacks stay 8 MB each");
    }
    pthread_attr_destroy(&attr);
  }
  if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
    Logger("rigd.trigger")->warn("mlockall failed ({}); page faults may delay releases", std::strerror(errno));
    return false;
  }
  return true;
}

struct FireScheduler::Impl {
  std::mutex mu;
  std::condition_variable cv;
  std::function<void()> job;
  bool done = false;
  bool stop = false;
  bool rt = false;
  std::thread thread;
};

FireScheduler::FireScheduler(bool realtime) : impl_(std::make_unique<Impl>()) {
  impl_->thread = std::thread([this, realtime] {
    Impl& s = *impl_;
    if (realtime) {
      sched_param p{};
      p.sched_priority = 80;
      int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p);
      if (rc != 0) {
        Logger("rigd.trigger")->warn("SCHED_FIFO not permitted ({}); releases use the normal scheduler "
                                     "(grant CAP_SYS_NICE / LimitRTPRIO in the systemd unit)",
                                     std::strerror(rc));
      }
      std::lock_guard lock(s.mu);
      s.rt = rc == 0;
    }
    std::unique_lock lock(s.mu);
    while (true) {
      s.cv.wait(lock, [&] { return s.stop || s.job; });
      if (s.stop) return;
      auto job = std::move(s.job);
      s.job = nullptr;
      lock.unlock();
      job();
      lock.lock();
      s.done = true;
      s.cv.notify_all();
    }
  });
}

FireScheduler::~FireScheduler() {
  {
    std::lock_guard lock(impl_->mu);
    impl_->stop = true;
  }
  impl_->cv.notify_all();
  impl_->thread.join();
}

bool FireScheduler::realtime_active() const {
  std::lock_guard lock(impl_->mu);
  return impl_->rt;
}

Result<FireResult> FireScheduler::Run(const FirePlan& fire_plan, LineDriver& driver, MonoNs pulse_ns) {
  const std::vector<Release>& plan = fire_plan.releases;
  for (const Release& r : plan) {
    if (fire_plan.strobe_ns && r.at_ns > fire_plan.strobe_ns) {
      return MakeError(ErrorCode::kInvalidArgument, "the strobe is planned before a release");
    }
  }
  FireResult result;
  result.fired_ns.assign(plan.size(), 0);
  result.errors.assign(plan.size(), "");
  std::vector<size_t> order(plan.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return plan[a].at_ns < plan[b].at_ns; });
  Status failed;
  auto job = [&] {
    // Never start behind the plan: shift it as a whole so its first release is kMinLeadNs ahead.
    if (!order.empty()) {
      MonoNs earliest = plan[order[0]].at_ns, now = NowMono();
      if (now + kMinLeadNs > earliest) result.shift_ns = now + kMinLeadNs - earliest;
    }
    size_t i = 0;
    std::vector<int> all;
    while (i < order.size()) {
      MonoNs due = plan[order[i]].at_ns + result.shift_ns;
      std::vector<size_t> group;
      while (i < order.size() && plan[order[i]].at_ns + result.shift_ns - due <= kGroupNs) group.push_back(order[i++]);
      std::vector<int> cams;
      for (size_t g : group) cams.push_back(plan[g].camera);
      SleepUntilMonoSpin(due, kSpinNs);
      // The lines change inside the driver call (one ioctl per request); stamp its start.
      MonoNs now = NowMono();
      Status st = driver.SetRelease(cams, true);
      for (size_t g : group) {
        if (st.ok()) result.fired_ns[g] = now;
        else result.errors[g] = st.error().ToString();
      }
      all.insert(all.end(), cams.begin(), cams.end());
    }
    if (fire_plan.strobe_ns) {
      SleepUntilMonoSpin(fire_plan.strobe_ns + result.shift_ns, kSpinNs);
      MonoNs now = NowMono();
      if (Status st = driver.SetStrobe(true); st.ok()) result.strobe_fired_ns = now;
      else result.strobe_error = st.error().ToString();
    }
    SleepUntilMono(NowMono() + pulse_ns);
    if (Status st = driver.SetRelease(all, false); !st.ok()) failed = st;
    if (result.strobe_fired_ns) (void)driver.SetStrobe(false);  // the flash fired on the rising edge
  };
  {
    std::unique_lock lock(impl_->mu);
    impl_->done = false;
    impl_->job = job;
    impl_->cv.notify_all();
    impl_->cv.wait(lock, [&] { return impl_->done; });
  }
  if (!failed.ok()) return failed.error().WithContext("releasing the shutter lines");
  return result;
}

}  // namespace facerig::rigd
