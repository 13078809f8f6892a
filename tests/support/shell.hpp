// A command line run through sh -c as a user would type it (pipes, redirections), for
// tests that check what the tagtruth program prints and how it exits.
#pragma once

#include <string>

namespace tagtruth::testing {

struct ShellResult {
  int code = -1;    // exit code, or 128 + signal; -1 when the shell could not start
  std::string out;  // stdout and stderr, interleaved as written
};

// Runs `cmd 2>&1` and waits for it.
[[nodiscard]] ShellResult runShell(const std::string& cmd);

// The tagtruth binary of this build tree with args, stdin from /dev/null.
[[nodiscard]] ShellResult runTagtruth(const std::string& args);

}  // namespace tagtruth::testing
