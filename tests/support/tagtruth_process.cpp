#include "tagtruth_process.hpp"

#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>

namespace tagtruth::testing {

namespace {

int msLeft(std::chrono::steady_clock::time_point end) {
  return static_cast<int>(
      std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now())
          .count());
}

}  // namespace

std::string tagtruthBinary() {
  return TAGTRUTH_EXE;
}

std::vector<std::string> tagtruthArgv(const std::vector<std::string>& args) {
  std::vector<std::string> argv;
  // TAGTRUTH_EMULATOR: the emulator's words joined by '|' ("" when not cross-compiling).
  const std::string emulator = TAGTRUTH_EMULATOR;
  for (std::size_t from = 0; from < emulator.size();) {
    const std::size_t bar = std::min(emulator.find('|', from), emulator.size());
    if (bar > from) argv.push_back(emulator.substr(from, bar - from));
    from = bar + 1;
  }
  argv.push_back(tagtruthBinary());
  argv.insert(argv.end(), args.begin(), args.end());
  return argv;
}

std::string tagtruthCommand() {
  std::string command;
  for (const std::string& word : tagtruthArgv()) {
    std::string quoted = "'";
    for (const char c : word) quoted += c == '\'' ? std::string("'\\''") : std::string(1, c);
    command += (command.empty() ? "" : " ") + quoted + "'";
  }
  return command;
}

TagtruthProcess::TagtruthProcess(const std::vector<std::string>& args,
                                 const std::vector<std::string>& env) {
  std::vector<std::string> words = tagtruthArgv(args);
  std::vector<std::string> environment = env;  // copied before fork: the child only reads
  std::vector<char*> argv;
  for (std::string& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);
  int fds[2];
  if (::pipe(fds) != 0) return;
  pid_ = ::fork();
  if (pid_ == 0) {
    ::dup2(fds[1], 1);
    ::dup2(fds[1], 2);
    ::close(fds[0]);
    ::close(fds[1]);
    for (std::string& e : environment) ::putenv(e.data());
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  ::close(fds[1]);
  fd_ = fds[0];
}

TagtruthProcess::~TagtruthProcess() {
  if (pid_ > 0 && code_ < 0) {
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
  }
  if (fd_ >= 0) ::close(fd_);
}

bool TagtruthProcess::waitFor(const std::string& needle, int timeout_ms) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (out_.find(needle) == std::string::npos) {
    const int left = msLeft(end);
    if (left <= 0 || !readSome(left)) return false;
  }
  return true;
}

std::string TagtruthProcess::lineAfter(const std::string& needle, int timeout_ms) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  for (;;) {
    const std::size_t at = out_.find(needle);
    if (at != std::string::npos) {
      const std::size_t from = at + needle.size();
      const std::size_t nl = out_.find('\n', from);
      if (nl != std::string::npos) return out_.substr(from, nl - from);
    }
    const int left = msLeft(end);
    if (left <= 0 || !readSome(left)) return "";
  }
}

int TagtruthProcess::wait(int timeout_ms) {
  if (pid_ <= 0) return -1;
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  for (;;) {
    const int left = msLeft(end);
    if (left <= 0) {
      out_ += "\n[test: no exit within " + std::to_string(timeout_ms) + " ms: killed]\n";
      ::kill(pid_, SIGKILL);
      break;
    }
    if (!readSome(left) && msLeft(end) > 0) break;  // end of output
  }
  int status = 0;
  if (::waitpid(pid_, &status, 0) != pid_) return -1;
  code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return code_;
}

void TagtruthProcess::signal(int signal_number) const {
  if (pid_ > 0) ::kill(pid_, signal_number);
}

bool TagtruthProcess::readSome(int timeout_ms) {
  pollfd p{fd_, POLLIN, 0};
  if (::poll(&p, 1, timeout_ms) <= 0) return false;
  char buf[4096];
  const ssize_t n = ::read(fd_, buf, sizeof buf);
  if (n <= 0) return false;
  out_.append(buf, static_cast<std::size_t>(n));
  return true;
}

}  // namespace tagtruth::testing
