#include "tagtruth/platform/linux/realtime.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>

namespace tagtruth::platform {

namespace {

std::string limitText(int resource) {
  rlimit lim{};
  if (getrlimit(resource, &lim) != 0) return "unknown";
  if (lim.rlim_cur == RLIM_INFINITY) return "unlimited";
  return std::to_string(static_cast<unsigned long long>(lim.rlim_cur));
}

std::atomic<int> g_signal{0};
static_assert(std::atomic<int>::is_always_lock_free, "the handler stores to it");

extern "C" void onShutdownSignal(int sig) {
  if (g_signal.exchange(sig) != 0) {  // second signal: the default action, now
    std::signal(sig, SIG_DFL);
    std::raise(sig);
  }
}

// Touch a stack region now so that, with memory locked, the loop never faults on it.
void prefaultStack() {
  constexpr std::size_t kBytes = 256 * 1024;
  volatile unsigned char stack[kBytes];
  for (std::size_t i = 0; i < kBytes; i += 4096) stack[i] = 0;  // one write per page
  (void)stack[0];  // a volatile read: the array is used, the writes cannot be elided
}

}  // namespace

bool setThreadFifoPriority(int priority, std::string& error) {
  const int lo = sched_get_priority_min(SCHED_FIFO);
  const int hi = sched_get_priority_max(SCHED_FIFO);
  if (priority < lo || priority > hi) {
    error = "SCHED_FIFO priority " + std::to_string(priority) + " is out of range " +
            std::to_string(lo) + ".." + std::to_string(hi);
    return false;
  }
  sched_param param{};
  param.sched_priority = priority;
  const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);
  if (rc != 0) {
    error = "cannot set SCHED_FIFO priority " + std::to_string(priority) + ": " +
            std::strerror(rc) +
            (rc == EPERM
                 ? " (EPERM: needs CAP_SYS_NICE or RLIMIT_RTPRIO >= " + std::to_string(priority) +
                       ", now " + limitText(RLIMIT_RTPRIO) + "; systemd: LimitRTPRIO=)"
                 : "");
    return false;
  }
  return true;
}

bool setThreadAffinity(int cpu, std::string& error) {
  const long online = sysconf(_SC_NPROCESSORS_ONLN);
  if (cpu < 0 || cpu >= CPU_SETSIZE || (online > 0 && cpu >= online)) {
    error = "CPU " + std::to_string(cpu) + " does not exist (this machine has " +
            std::to_string(online) + " online: 0.." + std::to_string(online - 1) + ")";
    return false;
  }
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  const int rc = pthread_setaffinity_np(pthread_self(), sizeof(set), &set);
  if (rc != 0) {
    error = "cannot pin to CPU " + std::to_string(cpu) + ": " + std::strerror(rc) +
            " (outside this process's cpuset?)";
    return false;
  }
  return true;
}

bool lockAllMemory(std::string& error) {
  if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
    const int err = errno;
    error = std::string("mlockall failed: ") + std::strerror(err) +
            ((err == EPERM || err == ENOMEM)
                 ? " (needs CAP_IPC_LOCK or RLIMIT_MEMLOCK above the process size, now " +
                       limitText(RLIMIT_MEMLOCK) + " bytes; systemd: LimitMEMLOCK=infinity)"
                 : "");
    return false;
  }
  prefaultStack();
  return true;
}

bool applyRealtime(const RealtimeOptions& options, std::string& report) {
  bool all_ok = true;
  std::string error;
  auto line = [&report](const std::string& text) {
    if (!report.empty()) report += '\n';
    report += text;
  };
  if (options.lock_memory) {
    if (lockAllMemory(error))
      line("realtime: memory locked (mlockall)");
    else {
      line("realtime: " + error);
      all_ok = false;
    }
  }
  if (options.cpu >= 0) {
    if (setThreadAffinity(options.cpu, error))
      line("realtime: pinned to CPU " + std::to_string(options.cpu));
    else {
      line("realtime: " + error);
      all_ok = false;
    }
  }
  if (options.fifo_priority != 0) {
    if (setThreadFifoPriority(options.fifo_priority, error))
      line("realtime: SCHED_FIFO priority " + std::to_string(options.fifo_priority));
    else {
      line("realtime: " + error);
      all_ok = false;
    }
  }
  return all_ok;
}

void ShutdownSignal::install() {
  struct sigaction sa {};
  sa.sa_handler = onShutdownSignal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;  // no SA_RESTART: a blocking poll/read returns EINTR and the loop looks
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

bool ShutdownSignal::requested() {
  return g_signal.load(std::memory_order_relaxed) != 0;
}
int ShutdownSignal::signalNumber() {
  return g_signal.load(std::memory_order_relaxed);
}
void ShutdownSignal::clearForTesting() {
  g_signal.store(0);
}

}  // namespace tagtruth::platform
