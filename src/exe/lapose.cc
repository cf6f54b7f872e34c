// lapose <command> [options]: a thin dispatcher (as COLMAP's exe/colmap.cc).
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>

#include "exe/commands.h"
#include "lapose/util/error.h"
#include "lapose/util/memory.h"

namespace {

struct Command {
  const char* name;
  int (*run)(int, char**);
  const char* help;
};

const Command kCommands[] = {
    {"demo", lapose::RunDemo, "generate a short box-trainer video, track it live, compare with the ground truth"},
    {"track", lapose::RunTrack, "track the tooltip in 3D: video file, camera, image folder or dataset"},
    {"bench", lapose::RunBench, "fps and latency of the tracker, paper-faithful vs default (bench.json)"},
    {"generate", lapose::RunGenerate, "render a synthetic dataset with exact 3D ground truth"},
    {"calibrate", lapose::RunCalibrate, "scope intrinsics from chessboard images or a video"},
    {"metrics", lapose::RunMetrics, "skill metrics and an HTML session report from pose files"},
    {"eval", lapose::RunEval, "run the geometric pipeline over a dataset and measure it (Table 1, --sweep)"},
    {"detect", lapose::RunDetect, "the pixel detector alone: five shaft points per frame, as CSV"},
    {"annotate", lapose::RunAnnotate, "labels for real video from a per-frame pose CSV (marker, robot, EM)"},
    {"train", lapose::RunTrain, "train the shipped models from scratch: data, refiners, detector, checks (about 2 h 30 min)"},
};

void Usage() {
  std::printf("lapose %s: markerless 3D tooltip tracking for laparoscopic box trainers\n\n"
              "usage: lapose <command> [options]   (lapose <command> --help for its options)\n\n",
              LAPOSE_VERSION);
  for (const auto& c : kCommands) std::printf("  %-10s %s\n", c.name, c.help);
}

}  // namespace

int main(int argc, char** argv) {
  lapose::KeepFreedMemory();
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h") || !std::strcmp(argv[1], "help")) {
    Usage();
    return argc < 2 ? 1 : 0;
  }
  if (!std::strcmp(argv[1], "--version")) {
    std::printf("%s\n", LAPOSE_VERSION);
    return 0;
  }
  for (const auto& c : kCommands) {
    if (std::string(argv[1]) != c.name) continue;
    try {
      return c.run(argc - 1, argv + 1);
    } catch (const lapose::InputError& e) {
      std::fprintf(stderr, "lapose %s: error: %s\n", c.name, e.what());
      return 2;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "lapose %s: internal error: %s\n(please report this with the command line)\n", c.name,
                   e.what());
      return 3;
    }
  }
  std::fprintf(stderr, "lapose: unknown command '%s'\n\n", argv[1]);
  Usage();
  return 1;
}
