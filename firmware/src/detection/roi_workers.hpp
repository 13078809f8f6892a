// A fixed set of worker threads that, frame by frame, share out a list of jobs with the
// calling thread: the tracking detector's regions of interest run in parallel on the
// configured detector threads (the calling thread is one of them). Threads are started
// in the constructor and joined in the destructor; a frame's hand-out allocates nothing
// (a mutex, two condition variables and an atomic job counter).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>
#include <vector>

namespace tagtruth::firmware {

class RoiWorkers {
 public:
  // job(context, job_index, worker_index): worker_index 0 is the calling thread,
  // 1..workers the threads started here.
  using JobFn = void (*)(void* context, int job, int worker);

  explicit RoiWorkers(int workers);
  ~RoiWorkers();
  RoiWorkers(const RoiWorkers&) = delete;
  RoiWorkers& operator=(const RoiWorkers&) = delete;

  // Runs jobs 0..count-1, each exactly once, on the calling thread and the workers;
  // returns when all are done.
  void run(int count, JobFn fn, void* context);

  [[nodiscard]] int threads() const { return static_cast<int>(threads_.size()) + 1; }

 private:
  void workerLoop(int worker);
  void drain(int worker);

  std::vector<std::thread> threads_;
  std::mutex mutex_;
  std::condition_variable start_;
  std::condition_variable done_;
  std::uint64_t generation_ = 0;  // guarded by mutex_
  int busy_ = 0;                  // workers still on this generation, guarded by mutex_
  bool stop_ = false;             // guarded by mutex_
  JobFn fn_ = nullptr;
  void* context_ = nullptr;
  int count_ = 0;
  std::atomic<int> next_{0};
};

}  // namespace tagtruth::firmware
