// Runs the `colmap` command line by argv (never a shell string): one step, its output kept in a log
// file, its wall time measured. COLMAP 3.8 from Debian (no CUDA) is what the pipeline needs.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "common/base/result.h"

namespace facerig::recon {

struct ColmapStep {
  std::string command;            // "stereo_fusion"
  std::vector<std::string> args;  // "--workspace_path", "/x", ...
};

struct ColmapRun {
  double seconds = 0;
  std::filesystem::path log;  // stdout and stderr of the step
};

// Runs `executable command args...` with stdout and stderr to `log` (replaced). `executable` without a
// '/' is looked up on PATH. Errors: kNotFound when the executable does not exist (the message says
// how to install it and names the --colmap option); kInternal when the step exits non-zero or is
// killed, with the exit status and the last lines of its log.
// The step gets this process's environment plus OMP_WAIT_POLICY=PASSIVE unless that is set: COLMAP's
// OpenMP steps otherwise spin on every core they were given, and with another process on the cores
// `poisson_mesher` took 103 s instead of 16 s (depth 9, 114k points, 2 cores).
Result<ColmapRun> RunColmap(const std::string& executable, const ColmapStep& step, const std::filesystem::path& log);

// Whether `executable` can be run (found on PATH or as a path), and its first output line ("COLMAP 3.8 ...").
Result<std::string> ColmapVersion(const std::string& executable);

}  // namespace facerig::recon
