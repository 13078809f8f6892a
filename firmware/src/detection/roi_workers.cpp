#include "detection/roi_workers.hpp"

namespace tagtruth::firmware {

RoiWorkers::RoiWorkers(int workers) {
  threads_.reserve(static_cast<std::size_t>(workers > 0 ? workers : 0));
  for (int i = 0; i < workers; ++i) threads_.emplace_back([this, i] { workerLoop(i + 1); });
}

RoiWorkers::~RoiWorkers() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  start_.notify_all();
  for (std::thread& t : threads_) t.join();
}

void RoiWorkers::drain(int worker) {
  for (;;) {
    const int job = next_.fetch_add(1, std::memory_order_relaxed);
    if (job >= count_) return;
    fn_(context_, job, worker);
  }
}

void RoiWorkers::run(int count, JobFn fn, void* context) {
  if (count <= 0) return;
  if (threads_.empty() || count == 1) {
    for (int j = 0; j < count; ++j) fn(context, j, 0);
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    // fn_, context_ and count_ are published to the workers by the mutex.
    fn_ = fn;
    context_ = context;
    count_ = count;
    next_.store(0, std::memory_order_relaxed);
    busy_ = static_cast<int>(threads_.size());
    ++generation_;
  }
  start_.notify_all();
  drain(0);
  std::unique_lock<std::mutex> lock(mutex_);
  done_.wait(lock, [this] { return busy_ == 0; });
}

void RoiWorkers::workerLoop(int worker) {
  std::uint64_t seen = 0;
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      start_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
    }
    drain(worker);
    bool last = false;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      last = --busy_ == 0;
    }
    if (last) done_.notify_one();
  }
}

}  // namespace tagtruth::firmware
