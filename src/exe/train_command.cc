// lapose train: the shipped models' recipe, scripts/train-detector.sh, run
// from the CLI. The recipe is a shell script because its steps are Python
// trainers (Debian's PyTorch) and lapose commands; this command only maps
// flags onto the script's settings and replaces itself with the script, so
// that its progress lines, Ctrl-C and exit status (0, 2 bad settings, 3 no
// seed passed the guard) are the script's own.
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "exe/cli.h"
#include "exe/commands.h"
#include "lapose/util/error.h"

namespace lapose {
namespace fs = std::filesystem;

namespace {

constexpr int kMaxSteps = 10000000;  // a bound for the flags' check, far above any run's

// What `lapose train` may set; a setting whose flag is not given is left
// to the script's default (or a value already in the environment).
struct TrainCommandOptions {
  std::string data_dir, runs_dir, results_dir, models_out_dir;  // the script's LAPOSE_DATA etc.
  std::string seeds;                                            // DETECTOR_SEEDS, e.g. "10 11": tried in turn
  std::string script;                                           // the recipe; default: this source tree's

  void Check() const {
    if (!seeds.empty() && seeds.find_first_of("0123456789") == std::string::npos)
      throw InputError("--seeds '" + seeds + "': give the detector's seeds to try, in order, e.g. --seeds \"10 11\"");
    if (!fs::is_regular_file(script))
      throw InputError("the recipe '" + script +
                       "' is not there: lapose train runs the source tree's scripts/train-detector.sh; give "
                       "--script PATH if the tree has moved since the build");
  }
};

}  // namespace

int RunTrain(int argc, char** argv) {
  CLI::App app(
      "Train the shipped models from scratch with fixed seeds: generate the data, train the point-1 refiner, "
      "the two edge refiners and the detector (seed 10, two cosine cycles; the next seed only if it fails the "
      "validation guard), log whether each has the shipped file's weights (train/compare_models.py), "
      "install them, evaluate them through the C++ path and check PyTorch-vs-C++ parity. About 2 h 30 min "
      "on a 2-core CPU; every step resumes where it stopped. Runs scripts/train-detector.sh "
      "(docs/detector.md, \"Training\"); flags not given keep the script's defaults or the environment's "
      "settings (GENERATE_ARGS, TRAIN_ARGS, ... in the script's header).",
      "lapose train");
  TrainCommandOptions o;
#ifdef LAPOSE_SOURCE_DIR
  o.script = (fs::path(LAPOSE_SOURCE_DIR) / "scripts" / "train-detector.sh").string();
#endif
  bool dry_run = false;
  app.add_option("--data", o.data_dir,
                 "data sets: made here where missing, read where present (default: the tree's data/)");
  app.add_option("--runs", o.runs_dir, "training runs and their checkpoints (default: the tree's runs/)");
  app.add_option("--results", o.results_dir, "evaluations (default: the tree's results/)");
  app.add_option(
      "--models-out", o.models_out_dir,
      "where the four trained models are installed (default: the tree's models/, replacing the shipped ones)");
  app.add_option("--seeds", o.seeds, "the detector's seeds, tried in turn (default \"10 11\")");
  // The counts: flag, the script's setting, its range, help. Only those
  // given reach the script (CLI11's count()).
  struct Count {
    const char* flag;
    const char* setting;
    int min, max;
    const char* help;
    int value = 0;
    CLI::Option* option = nullptr;
  };
  std::vector<Count> counts = {
      {"--candidates", "DETECTOR_CANDIDATES", 1, 100,
       "seeds that must pass the guard before the choice among them (default 1)"},
      {"--steps", "STEPS", 1, kMaxSteps, "the detector's first cycle, in steps (default 7000)"},
      {"--restart-steps", "DETECTOR_RESTART_STEPS", 0, kMaxSteps, "its second cycle, in steps (default 3500; 0: none)"},
      {"--refiner-steps", "REFINER_STEPS", 1, kMaxSteps, "the point-1 refiner, in steps (default 15000)"},
      {"--edge-refiner-steps", "EDGE_REFINER_STEPS", 1, kMaxSteps, "the edge refiner, in steps (default 24000)"},
      {"--edge-refiner-small-steps", "EDGE_REFINER_SMALL_STEPS", 1, kMaxSteps,
       "the small-frame edge refiner, in steps (default 24000)"},
  };
  for (Count& c : counts) c.option = app.add_option(c.flag, c.value, c.help)->check(CLI::Range(c.min, c.max));
  int torch_threads = 0;
  CLI::Option* threads = app.add_option("--threads", torch_threads,
                                        "PyTorch threads of every trainer (default 2; 1 leaves a core free and takes "
                                        "about 1.8x as long, and gives other floats: docs/detector.md)")
                             ->check(CLI::Range(1, 256));
  app.add_option("--script", o.script, "the recipe to run (default: this build's source tree's)");
  app.add_flag("--dry-run", dry_run, "print the settings and the command, run nothing");
  bool exit_now;
  const int rc = ParseOrExit(app, argc, argv, &exit_now);
  if (exit_now) return rc;
  o.Check();

  // The script works from the tree's root (it cds there): paths given
  // relative to here are made absolute first.
  std::map<std::string, std::string> env;
  auto path = [&](const char* name, const std::string& p) {
    if (!p.empty()) env[name] = fs::absolute(p).lexically_normal().string();
  };
  path("LAPOSE_DATA", o.data_dir);
  path("LAPOSE_RUNS", o.runs_dir);
  path("LAPOSE_RESULTS", o.results_dir);
  path("LAPOSE_MODELS_OUT", o.models_out_dir);
  if (!o.seeds.empty()) env["DETECTOR_SEEDS"] = o.seeds;
  for (const Count& c : counts)
    if (c.option->count()) env[c.setting] = std::to_string(c.value);
  if (threads->count()) {
    // Appended: the trainers' flags parse last-wins, and TRAIN_ARGS may
    // already hold others (the recipe's CI test sets batch and steps there).
    const char* given = std::getenv("TRAIN_ARGS");
    env["TRAIN_ARGS"] =
        (given && *given ? std::string(given) + " " : std::string()) + "--threads " + std::to_string(torch_threads);
  }
  // The recipe's evaluations run this very binary unless told otherwise.
  if (!std::getenv("LAPOSE")) {
    std::error_code ec;
    const fs::path self = fs::read_symlink("/proc/self/exe", ec);
    if (!ec) env["LAPOSE"] = self.string();
  }
  const std::string script = fs::absolute(o.script).lexically_normal().string();
  for (const auto& [name, value] : env) std::fprintf(stderr, "lapose train: %s=%s\n", name.c_str(), value.c_str());
  std::fprintf(stderr, "lapose train: bash %s\n", script.c_str());
  if (dry_run) return 0;
  std::fflush(nullptr);
  for (const auto& [name, value] : env) setenv(name.c_str(), value.c_str(), 1);
  execl("/bin/bash", "bash", script.c_str(), static_cast<char*>(nullptr));
  throw InputError("cannot run /bin/bash " + script + ": " + std::strerror(errno));
}

}  // namespace lapose
