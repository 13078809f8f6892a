// The tagtruth subcommands. Each returns the process exit code:
// 0 success, 1 runtime failure, 2 bad usage or bad configuration.
#pragma once

namespace tagtruth::firmware {

struct Command {
  const char* name;
  const char* summary;
  int (*main)(int argc, char** argv);  // argv[0] is the subcommand name
};

// The table lives in commands.cpp; each subcommand is defined in its own file.
extern const Command kCommands[];
extern const int kCommandCount;

int dispatch(int argc, char** argv);

}  // namespace tagtruth::firmware
