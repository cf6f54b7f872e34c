// A bounded queue between two pipeline stages, in the spirit of MediaPipe's
// flow limiter: in live mode a full queue drops its oldest item so that the
// next stage always works on the newest frame (latency stays bounded); in
// offline mode Push blocks instead, so that every frame is processed.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>

namespace lapose {

template <typename T>
class BoundedQueue {
 public:
  enum class Policy { kKeepNewest, kBlock };

  BoundedQueue(size_t capacity, Policy policy) : capacity_(capacity < 1 ? 1 : capacity), policy_(policy) {}

  // False once the queue is closed (the item is then discarded). With
  // kKeepNewest, an item pushed out to make room is returned in *dropped.
  bool Push(T item, std::optional<T>* dropped = nullptr) {
    std::unique_lock<std::mutex> lock(mu_);
    if (policy_ == Policy::kBlock) not_full_.wait(lock, [&] { return closed_ || items_.size() < capacity_; });
    if (closed_) return false;
    if (items_.size() >= capacity_) {
      if (dropped) *dropped = std::move(items_.front());
      items_.pop_front();
      ++drops_;
    }
    items_.push_back(std::move(item));
    not_empty_.notify_one();
    return true;
  }

  // Blocks until an item is there (true) or the queue is closed and empty.
  bool Pop(T* item) {
    std::unique_lock<std::mutex> lock(mu_);
    not_empty_.wait(lock, [&] { return closed_ || !items_.empty(); });
    if (items_.empty()) return false;
    *item = std::move(items_.front());
    items_.pop_front();
    not_full_.notify_one();
    return true;
  }

  // No more pushes; Pop drains what is left, then returns false.
  void Close() {
    std::lock_guard<std::mutex> lock(mu_);
    closed_ = true;
    not_empty_.notify_all();
    not_full_.notify_all();
  }

  int64_t drops() const {
    std::lock_guard<std::mutex> lock(mu_);
    return drops_;
  }

 private:
  const size_t capacity_;
  const Policy policy_;
  mutable std::mutex mu_;
  std::condition_variable not_empty_, not_full_;
  std::deque<T> items_;
  bool closed_ = false;
  int64_t drops_ = 0;
};

}  // namespace lapose
