// Exposure feedback: the hot-shoe X-sync contact of each body closes at the exposure instant. A
// Feedback backend timestamps those edges on CLOCK_MONOTONIC (the trigger's clock) from a reader thread
// so no edge is lost between captures. Backends by name:
//   "gpio"  libgpiod 1.6 falling-edge events on the feedback input lines (<= 64 per bulk request, one
//           chip each, several requests for 68 bodies). The kernel stamps GPIO v1 events with
//           CLOCK_MONOTONIC since Linux 5.7.
//   "none"  no feedback: spreads are not measured (captures say so).
// Plug-in backends bring their own (the sim's reports hw_sim's X-sync edges).
#pragma once

#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/base/time.h"
#include "common/rig/rig_spec.h"

namespace facerig::rigd {

struct Edge {
  int camera = 0;
  MonoNs time_ns = 0;
};

class Feedback {
 public:
  virtual ~Feedback() = default;
  virtual std::string name() const = 0;
  virtual bool measures() const { return true; }
  // Drops edges received so far (call before firing).
  void Flush();
  // Edges received until every camera in `expect` has one or `deadline` passes. Edges of other cameras
  // and second edges are returned too (they flag the capture).
  std::vector<Edge> Collect(const std::set<int>& expect, MonoNs deadline);

 protected:
  // Called by a backend's reader thread for each edge.
  void Push(const Edge& e);

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Edge> edges_;
};

// The built-in backends: "gpio" (the rig's feedback lines), "none".
Result<std::unique_ptr<Feedback>> CreateFeedback(const std::string& name, const RigSpec& rig);

}  // namespace facerig::rigd
