// One Run<Command>(argc, argv) per `lapose <command>`: parse flags into an
// options struct, call the library, print the result. No logic beyond that.
#pragma once

namespace lapose {

int RunGenerate(int argc, char** argv);
int RunDemo(int argc, char** argv);
int RunCalibrate(int argc, char** argv);
int RunAnnotate(int argc, char** argv);
int RunEval(int argc, char** argv);
int RunDetect(int argc, char** argv);
int RunTrack(int argc, char** argv);
int RunBench(int argc, char** argv);
int RunMetrics(int argc, char** argv);
int RunTrain(int argc, char** argv);

}  // namespace lapose
