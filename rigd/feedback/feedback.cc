#include "rigd/feedback/feedback.h"

#include <fmt/format.h>
#include <gpiod.h>

#include <atomic>
#include <chrono>
#include <cstring>
#include <thread>

#include "common/base/log.h"
#include "common/rig/line_plan.h"

namespace facerig::rigd {

void Feedback::Flush() {
  std::lock_guard lock(mu_);
  edges_.clear();
}

void Feedback::Push(const Edge& e) {
  {
    std::lock_guard lock(mu_);
    edges_.push_back(e);
  }
  cv_.notify_all();
}

std::vector<Edge> Feedback::Collect(const std::set<int>& expect, MonoNs deadline) {
  std::vector<Edge> out;
  std::set<int> missing = expect;
  std::unique_lock lock(mu_);
  while (true) {
    while (!edges_.empty()) {
      out.push_back(edges_.front());
      missing.erase(edges_.front().camera);
      edges_.pop_front();
    }
    if (missing.empty()) return out;
    auto when = std::chrono::steady_clock::time_point(std::chrono::nanoseconds(deadline));
    if (!cv_.wait_until(lock, when, [&] { return !edges_.empty(); })) return out;
  }
}

namespace {

class NoFeedback : public Feedback {
 public:
  std::string name() const override { return "none"; }
  bool measures() const override { return false; }
};

class GpioFeedback : public Feedback {
 public:
  ~GpioFeedback() override {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    for (auto& r : reqs_) {
      gpiod_line_release_bulk(&r.bulk);
      gpiod_chip_close(r.chip);
    }
  }
  std::string name() const override { return "gpio"; }

  Status Open(const RigSpec& rig) {
    std::vector<std::optional<GpioLine>> lines;
    for (const auto& c : rig.cameras) lines.push_back(c.feedback);
    for (const LineRequestPlan& p : PlanLineRequests(lines)) {
      Req r;
      r.chip = gpiod_chip_open_by_name(p.chip.c_str());
      if (!r.chip) {
        return MakeError(ErrorCode::kUnavailable,
                         fmt::format("cannot open {} for feedback lines: {}", p.chip, std::strerror(errno)));
      }
      std::vector<unsigned int> offs(p.offsets.begin(), p.offsets.end());
      if (gpiod_chip_get_lines(r.chip, offs.data(), static_cast<unsigned>(offs.size()), &r.bulk) != 0 ||
          gpiod_line_request_bulk_falling_edge_events(&r.bulk, "rigd-xsync") != 0) {
        gpiod_chip_close(r.chip);
        return MakeError(ErrorCode::kUnavailable,
                         fmt::format("{}: requesting feedback edge events failed: {}", p.chip, std::strerror(errno)));
      }
      for (size_t i = 0; i < offs.size(); ++i) r.camera_of[offs[i]] = p.cameras[i];
      reqs_.push_back(std::move(r));
    }
    thread_ = std::thread([this] { Loop(); });
    return OkStatus();
  }

 private:
  struct Req {
    gpiod_chip* chip = nullptr;
    gpiod_line_bulk bulk{};
    std::map<unsigned, int> camera_of;
  };
  void Loop() {
    while (!stop_) {
      for (auto& r : reqs_) {
        gpiod_line_bulk ready;
        timespec ts{0, 10'000'000};
        int rc = gpiod_line_event_wait_bulk(&r.bulk, &ts, &ready);
        if (rc <= 0) continue;
        for (unsigned i = 0; i < gpiod_line_bulk_num_lines(&ready); ++i) {
          gpiod_line* line = gpiod_line_bulk_get_line(&ready, i);
          gpiod_line_event ev[16];
          int n = gpiod_line_event_read_multiple(line, ev, 16);
          for (int k = 0; k < n; ++k) {
            MonoNs t = static_cast<MonoNs>(ev[k].ts.tv_sec) * kNsPerS + ev[k].ts.tv_nsec;
            Push({r.camera_of[gpiod_line_offset(line)], t});
          }
        }
      }
    }
  }
  std::vector<Req> reqs_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace

Result<std::unique_ptr<Feedback>> CreateFeedback(const std::string& name, const RigSpec& rig) {
  if (name == "none") return std::unique_ptr<Feedback>(new NoFeedback());
  if (name == "gpio") {
    auto f = std::make_unique<GpioFeedback>();
    FR_RETURN_IF_ERROR(f->Open(rig));
    return std::unique_ptr<Feedback>(std::move(f));
  }
  return MakeError(ErrorCode::kNotFound, fmt::format("no built-in feedback backend '{}' (gpio, none)", name));
}

}  // namespace facerig::rigd
