// The "sim" plug-in backend: rigd driving hw_sim's simulated rig instead of bodies, lines and a person.
// It is one more backend (libcamera's virtual pipeline), registered by RegisterSimBackend(): its cameras
// are the SimWorld's bodies, its trigger the gpio scheduler over the world's lines, its feedback the
// world's X-sync edges, its USB port control the world's reset / power-cycle cures, its stage poses the
// rendered subject and writes its ground truth, and it adds the `sim` section of rigd.json and the
// commands `sim-fault` and `sim-clear`.
//
// Built and linked into rigd only with the CMake option FACERIG_SIM_BACKEND (on by default).
#pragma once

#include <memory>

#include "hw_sim/rig/sim_options.h"
#include "hw_sim/rig/sim_world.h"
#include "rigd/backend/rig_backend.h"

namespace facerig::rigd {

// The parsed `sim` section: hw_sim's options, paths resolved against the config file's folder.
struct SimSection : ConfigSection {
  sim::SimOptions options;
};

// Registers "sim" for cameras, trigger, feedback, stage and usb_control (idempotent).
void RegisterSimBackend();

// The sim options of a config loaded with the sim registered (null otherwise).
const sim::SimOptions* SimOptionsOf(const DaemonConfig& config);
// The world of a running sim backend (null if `backend` is not the sim's), for tests and benchmarks
// that inject faults or read the truth.
sim::SimWorld* SimWorldOf(const RigBackend* backend);

// The parts over a world the caller owns (unit tests and benchmarks of one part).
Result<std::unique_ptr<Camera>> MakeSimCamera(const CameraSpec& spec, sim::SimWorld* world);
std::unique_ptr<Trigger> MakeSimTrigger(sim::SimWorld* world, const TriggerContext& context);
std::unique_ptr<Feedback> MakeSimFeedback(sim::SimWorld* world);
std::unique_ptr<PortControl> MakeSimPortControl(sim::SimWorld* world);

}  // namespace facerig::rigd
