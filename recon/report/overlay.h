// Pictures of a registration for people to look at (issue #13 part 4): the TU mesh drawn over its scan
// from the front and at three-quarter, and the colour bar every residual picture carries.
//
// Views: orthographic, along the template's own axes carried into the scan's frame (the rotation of
// the best rigid fit, Umeyama, of the template's face vertices onto the TU mesh's), so a scan in any
// pose is seen from the face's front; view k looks at the face from yaw_deg[k] about its up axis. Each
// pixel is one ray (Embree, SurfaceIndex::Rays) against the scan and the TU mesh: the scan is shaded
// grey (headlight Lambert), the TU mesh's edges are drawn where the TU surface is not hidden behind the
// scan by more than hidden_mm (within half a pixel of a triangle's side), coloured by the vertex residual (0 mm blue ..
// residual_max_mm red, the heat map's ramp); TU surface with no scan behind it is shaded dark blue (what the scan did
// not see).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "recon/geom/surface_index.h"
#include "recon/mesh/mesh.h"
#include "recon/template/template.h"

namespace facerig::recon {

struct RgbImage {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // row-major, width * height * 3
  uint8_t* at(int x, int y) { return &rgb[(static_cast<size_t>(y) * width + x) * 3]; }
  const uint8_t* at(int x, int y) const { return &rgb[(static_cast<size_t>(y) * width + x) * 3]; }
};

struct OverlayOptions {
  int view_size = 800;                      // pixels per view (square)
  std::array<double, 2> yaw_deg = {0, 35};  // the views: front and three-quarter, degrees about the face's up
  double residual_max_mm = 0.5;             // red end of the edge colours, mm
  double hidden_mm = 1.0;                   // TU edges this far behind the scan are not drawn, mm
  double margin = 0.25;                     // border around the narrow face, fraction of its half-extent
  Status Check() const;
};

// The residual ramp: t in [0, 1] -> blue, green, red (RGB8).
std::array<uint8_t, 3> ResidualColour(double t);

// Both views side by side, each titled, with a colour bar below. `residual_mm`: #V, the TU vertices'
// distance to the scan (-1 = unmatched: drawn grey).
Result<RgbImage> RenderOverlay(const Template& tmpl, const Mesh& tu, const Eigen::VectorXd& residual_mm,
                               const SurfaceIndex& scan, const OverlayOptions& options = {});

// Adds a strip below `image`: the ramp from 0 to max_mm with labelled ends and middle, `title` (with
// its unit), and a grey swatch labelled `grey_label` when not empty.
void AppendColourBar(RgbImage* image, double max_mm, const std::string& title, const std::string& grey_label);

}  // namespace facerig::recon
