#include "hw_sim/rig/photometry.h"

#include <cmath>
#include <functional>

#include "common/base/hash.h"

namespace facerig::sim {
namespace {
uint64_t Key(uint64_t a, uint64_t b) { return Mix64(a ^ Mix64(b + 0x5151ull)); }
uint64_t ModelKey(const std::string& model) { return Mix64(std::hash<std::string>{}(model) ^ 0xB0D1ull); }
}  // namespace

BodyPhotometry MakeBodyPhotometry(const std::string& model, int camera, uint64_t rig_seed, const PhotometryOptions& o) {
  const uint64_t mk = ModelKey(model);  // the same for every body of the model, in every rig
  const uint64_t bk = Key(rig_seed, static_cast<uint64_t>(camera) + 1);
  BodyPhotometry p;
  const double model_ev = o.model_ev_min + (o.model_ev_max - o.model_ev_min) * HashToUnit(Mix64(mk));
  const double body_ev = o.body_ev_sd * HashToGauss(Mix64(bk + 1));
  p.exposure = std::exp2(model_ev + body_ev);
  for (int ch : {0, 2}) {
    p.white_balance[ch] =
        (1 + o.model_wb_sd * HashToGauss(Mix64(mk + 10 + ch))) * (1 + o.body_wb_sd * HashToGauss(Mix64(bk + 10 + ch)));
  }
  return p;
}

double ShotFlicker(uint64_t rig_seed, int camera, uint64_t shot_key, const PhotometryOptions& o) {
  return std::exp2(o.flicker_ev_sd * HashToGauss(Key(Key(rig_seed, static_cast<uint64_t>(camera) + 7), shot_key)));
}

double FlashOutput(uint64_t take_key, int head, const PhotometryOptions& o) {
  return std::exp2(o.flash_ev_sd * HashToGauss(Key(take_key, static_cast<uint64_t>(head) + 0xF1A5ull)));
}

}  // namespace facerig::sim
