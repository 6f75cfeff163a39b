#include "gonio/planner/thread_pool.h"

#include <exception>
#include <utility>

namespace gonio::planner {

ThreadPool::ThreadPool(int threads) {
  if (threads <= 0) threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  for (int i = 1; i < threads; ++i) workers_.emplace_back([this] { work(); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  for (auto& w : workers_) w.join();
}

// Takes indices until none is left. Called with the mutex held; releases it while running fn.
void ThreadPool::drain() {
  std::unique_lock lock(mutex_, std::adopt_lock);
  while (next_ < end_) {
    const std::size_t i = next_++;
    ++active_;
    lock.unlock();
    try {
      (*job_)(i);
    } catch (...) {
      std::lock_guard g(mutex_);
      if (!error_) error_ = std::current_exception();
    }
    lock.lock();
    --active_;
  }
  if (active_ == 0) done_.notify_all();
  lock.release();
}

void ThreadPool::work() {
  std::unique_lock lock(mutex_);
  std::uint64_t seen = generation_;
  for (;;) {
    wake_.wait(lock, [&] { return stop_ || generation_ != seen; });
    if (stop_) return;
    seen = generation_;
    lock.release();  // drain() adopts the held lock and returns holding it
    drain();
    lock = std::unique_lock(mutex_, std::adopt_lock);
  }
}

void ThreadPool::for_each(std::size_t n, const std::function<void(std::size_t)>& fn) {
  if (n == 0) return;
  std::unique_lock lock(mutex_);
  job_ = &fn;
  next_ = 0;
  end_ = n;
  error_ = nullptr;
  ++generation_;
  wake_.notify_all();
  lock.release();
  drain();
  lock = std::unique_lock(mutex_, std::adopt_lock);
  done_.wait(lock, [&] { return next_ >= end_ && active_ == 0; });
  job_ = nullptr;
  if (error_) std::rethrow_exception(std::exchange(error_, nullptr));
}

}  // namespace gonio::planner
