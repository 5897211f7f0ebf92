#include "recon/testing/skin_template.h"

#include <map>
#include <memory>
#include <mutex>
#include <stdexcept>

namespace facerig::recon::testing {

const Template& SkinTemplate(int identities) {
  static std::mutex mu;
  static auto* loaded = new std::map<int, std::unique_ptr<Template>>;
  std::lock_guard<std::mutex> lock(mu);
  auto& t = (*loaded)[identities];
  if (!t) {
    TemplateOptions o;
    o.expressions = false;
    o.identities = identities;
    auto r = LoadTemplate(o);
    if (!r.ok()) throw std::runtime_error(r.error().ToString());
    t = std::make_unique<Template>(std::move(*r));
  }
  return *t;
}

}  // namespace facerig::recon::testing
