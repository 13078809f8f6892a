#include "shell.hpp"

#include <sys/wait.h>

#include <cstdio>

#include "tagtruth_process.hpp"

namespace tagtruth::testing {

ShellResult runShell(const std::string& cmd) {
  ShellResult r;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (p == nullptr) return r;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof(buf), p)) > 0) r.out.append(buf, n);
  const int status = ::pclose(p);
  if (status == -1) return r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return r;
}

ShellResult runTagtruth(const std::string& args) {
  return runShell(tagtruthCommand() + " " + args + " </dev/null");
}

}  // namespace tagtruth::testing
