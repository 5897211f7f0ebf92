// The line-based triggers ("gpio", and plug-ins' over their own LineDriver) and the "usb" trigger.
#include <fmt/format.h>
#include <gpiod.h>

#include <algorithm>
#include <cstring>
#include <future>
#include <map>

#include "common/base/log.h"
#include "common/rig/line_plan.h"
#include "rigd/camera/camera_worker.h"
#include "rigd/trigger/trigger.h"

namespace facerig::rigd {
namespace {

// ---- libgpiod 1.6 -------------------------------------------------------------------------------------

// One bulk output request (<= 64 lines of one chip) and the values last written to it.
struct OutputRequest {
  gpiod_chip* chip = nullptr;
  gpiod_line_bulk bulk{};
  std::vector<int> values;
  std::vector<int> cameras;
};

class GpioOutputs {
 public:
  ~GpioOutputs() {
    for (auto& r : requests_) {
      gpiod_line_release_bulk(&r.bulk);
      gpiod_chip_close(r.chip);
    }
  }
  Status Request(const std::vector<std::optional<GpioLine>>& lines, const char* what) {
    for (const LineRequestPlan& p : PlanLineRequests(lines)) {
      OutputRequest r;
      r.chip = gpiod_chip_open_by_name(p.chip.c_str());
      if (!r.chip) {
        return MakeError(ErrorCode::kUnavailable, fmt::format("cannot open {} for {} lines: {} (is the user in "
                                                              "group gpio? see deploy/udev)",
                                                              p.chip, what, std::strerror(errno)));
      }
      std::vector<unsigned int> offs(p.offsets.begin(), p.offsets.end());
      if (gpiod_chip_get_lines(r.chip, offs.data(), static_cast<unsigned>(offs.size()), &r.bulk) != 0) {
        gpiod_chip_close(r.chip);
        return MakeError(ErrorCode::kInvalidArgument, fmt::format("{}: lines {} not available", p.chip, what));
      }
      r.values.assign(offs.size(), 0);
      if (gpiod_line_request_bulk_output(&r.bulk, "rigd", r.values.data()) != 0) {
        gpiod_chip_close(r.chip);
        return MakeError(ErrorCode::kUnavailable, fmt::format("{}: requesting {} {} lines failed: {}", p.chip,
                                                              offs.size(), what, std::strerror(errno)));
      }
      r.cameras = p.cameras;
      for (size_t i = 0; i < p.cameras.size(); ++i) where_[p.cameras[i]] = {requests_.size(), i};
      requests_.push_back(std::move(r));
    }
    return OkStatus();
  }
  // Sets `cameras`' lines (all, if empty and `all`), one ioctl per touched request.
  Status Set(const std::vector<int>& cameras, bool all, int value) {
    std::vector<bool> touched(requests_.size(), all);
    if (all) {
      for (auto& r : requests_) std::fill(r.values.begin(), r.values.end(), value);
    }
    for (int c : cameras) {
      auto it = where_.find(c);
      if (it == where_.end()) continue;
      requests_[it->second.first].values[it->second.second] = value;
      touched[it->second.first] = true;
    }
    for (size_t i = 0; i < requests_.size(); ++i) {
      if (touched[i] && gpiod_line_set_value_bulk(&requests_[i].bulk, requests_[i].values.data()) != 0) {
        return MakeError(ErrorCode::kIo, fmt::format("gpiod_line_set_value_bulk: {}", std::strerror(errno)));
      }
    }
    return OkStatus();
  }

 private:
  std::vector<OutputRequest> requests_;
  std::map<int, std::pair<size_t, size_t>> where_;
};

class GpioDriver : public LineDriver {
 public:
  Status Open(const RigSpec& rig) {
    std::vector<std::optional<GpioLine>> rel, foc;
    for (const auto& c : rig.cameras) {
      rel.push_back(c.release);
      foc.push_back(c.focus);
    }
    FR_RETURN_IF_ERROR(release_.Request(rel, "release"));
    if (rig.strobe) {
      FR_RETURN_IF_ERROR(strobe_.Request({rig.strobe}, "strobe"));
      has_strobe_ = true;
    }
    return focus_.Request(foc, "focus");
  }
  Status SetRelease(const std::vector<int>& cameras, bool active) override {
    return release_.Set(cameras, false, active ? 1 : 0);
  }
  Status SetFocus(bool held) override { return focus_.Set({}, true, held ? 1 : 0); }
  Status SetStrobe(bool active) override {
    if (!has_strobe_) return LineDriver::SetStrobe(active);
    return strobe_.Set({}, true, active ? 1 : 0);
  }
  bool has_strobe() const override { return has_strobe_; }

 private:
  GpioOutputs release_, focus_, strobe_;
  bool has_strobe_ = false;
};

class LineTrigger : public Trigger {
 public:
  LineTrigger(std::string name, std::unique_ptr<LineDriver> driver, const TriggerContext& ctx)
      : name_(std::move(name)), driver_(std::move(driver)), scheduler_(ctx.realtime), pulse_ns_(MsToNs(ctx.pulse_ms)) {}
  std::string name() const override { return name_; }
  Status SetFocus(bool held) override { return driver_->SetFocus(held); }
  Result<FireResult> Fire(const FirePlan& plan) override { return scheduler_.Run(plan, *driver_, pulse_ns_); }
  bool has_strobe() const override { return driver_->has_strobe(); }

 private:
  std::string name_;
  std::unique_ptr<LineDriver> driver_;
  FireScheduler scheduler_;
  MonoNs pulse_ns_;
};

// ---- USB (PTP remote release) -------------------------------------------------------------------------

class UsbTrigger : public Trigger {
 public:
  explicit UsbTrigger(std::vector<CameraWorker*> cams) : cams_(std::move(cams)) {}
  std::string name() const override { return "usb"; }
  Status SetFocus(bool) override { return OkStatus(); }  // bodies stay awake via their own settings
  Result<FireResult> Fire(const FirePlan& fire_plan) override {
    if (fire_plan.strobe_ns) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "the usb trigger cannot fire a strobe: flash_window sync needs backends.trigger gpio with a "
                       "strobe line in the rig file");
    }
    const std::vector<Release>& plan = fire_plan.releases;
    FireResult r;
    r.fired_ns.assign(plan.size(), 0);
    r.errors.assign(plan.size(), "");
    std::vector<std::future<std::pair<MonoNs, Status>>> futs;
    MonoNs earliest = plan.empty() ? 0 : std::min_element(plan.begin(), plan.end(), [](auto& a, auto& b) {
                                           return a.at_ns < b.at_ns;
                                         })->at_ns;
    MonoNs now = NowMono();
    if (!plan.empty() && now + 5 * kNsPerMs > earliest) r.shift_ns = now + 5 * kNsPerMs - earliest;
    for (const Release& rel : plan) {
      CameraWorker* w = cams_.at(rel.camera);
      futs.push_back(w->Post([at = rel.at_ns + r.shift_ns](Camera& c) {
        SleepUntilMonoSpin(at, 300 * kNsPerUs);
        MonoNs t = NowMono();
        return std::make_pair(t, c.TriggerCapture());
      }));
    }
    for (size_t i = 0; i < plan.size(); ++i) {
      auto [t, st] = futs[i].get();
      cams_.at(plan[i].camera)->Note(st);
      if (st.ok()) r.fired_ns[i] = t;
      else r.errors[i] = st.error().ToString();
    }
    return r;
  }

 private:
  std::vector<CameraWorker*> cams_;
};

}  // namespace

std::vector<std::string> TriggerNames() { return {"gpio", "usb"}; }

std::unique_ptr<Trigger> MakeLineTrigger(std::string name, std::unique_ptr<LineDriver> driver,
                                         const TriggerContext& context) {
  return std::make_unique<LineTrigger>(std::move(name), std::move(driver), context);
}

Result<std::unique_ptr<Trigger>> CreateTrigger(const std::string& name, const TriggerContext& ctx) {
  if (name == "gpio") {
    if (!ctx.rig) return MakeError(ErrorCode::kFailedPrecondition, "gpio trigger without a rig");
    auto d = std::make_unique<GpioDriver>();
    FR_RETURN_IF_ERROR(d->Open(*ctx.rig));
    return std::unique_ptr<Trigger>(new LineTrigger("gpio", std::move(d), ctx));
  }
  if (name == "usb") {
    if (ctx.cameras.empty()) return MakeError(ErrorCode::kFailedPrecondition, "usb trigger without cameras");
    return std::unique_ptr<Trigger>(new UsbTrigger(ctx.cameras));
  }
  return MakeError(ErrorCode::kNotFound, fmt::format("no built-in trigger backend '{}' (gpio, usb)", name));
}

}  // namespace facerig::rigd
