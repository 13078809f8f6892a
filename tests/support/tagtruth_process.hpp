// The built `tagtruth` binary as a child process, for tests that drive it as a user
// would: stdout and stderr on one pipe, read with timeouts, signals, the exit code.
#pragma once

#include <sys/types.h>

#include <string>
#include <vector>

namespace tagtruth::testing {

// The program built by this tree: $<TARGET_FILE:tagtruth>, passed by tests/CMakeLists.txt.
[[nodiscard]] std::string tagtruthBinary();
// The command line that starts it with `args`: in a cross build the emulator comes first
// (CMAKE_CROSSCOMPILING_EMULATOR, e.g. qemu-aarch64 -L SYSROOT), then the binary, then args.
// For execv/posix_spawn.
[[nodiscard]] std::vector<std::string> tagtruthArgv(const std::vector<std::string>& args = {});
// The same emulator and binary, each quoted for /bin/sh: the start of a command for
// std::system or popen ("tagtruthCommand() + \" report LOG.csv\"").
[[nodiscard]] std::string tagtruthCommand();

class TagtruthProcess {
 public:
  // Starts `tagtruth args...`; env entries ("NAME=value") are added to the environment.
  explicit TagtruthProcess(const std::vector<std::string>& args,
                           const std::vector<std::string>& env = {});
  ~TagtruthProcess();  // kills (SIGKILL) a process that was not waited for
  TagtruthProcess(const TagtruthProcess&) = delete;
  TagtruthProcess& operator=(const TagtruthProcess&) = delete;

  // Reads output until `needle` appears (true), or the timeout or end of output (false).
  bool waitFor(const std::string& needle, int timeout_ms);
  // Waits for a complete output line containing `needle` and returns what follows the
  // needle on that line ("" on timeout or end of output).
  std::string lineAfter(const std::string& needle, int timeout_ms);
  // Reads to the end of output and reaps the process: its exit code, 128 + signal, or -1.
  // A process still running after timeout_ms is killed (and the output says so).
  int wait(int timeout_ms = 120000);
  void signal(int signal_number) const;
  [[nodiscard]] const std::string& output() const { return out_; }

 private:
  bool readSome(int timeout_ms);

  pid_t pid_ = -1;
  int fd_ = -1;
  int code_ = -1;
  std::string out_;
};

}  // namespace tagtruth::testing
