#include "spacevla/anchor_server/event_journal.hpp"

#include <algorithm>

namespace spacevla::anchor_server {

EventJournal::EventJournal(std::string stream_id, size_t capacity)
    : stream_id_(std::move(stream_id)), capacity_(std::max<size_t>(capacity, 1)) {}

uint64_t EventJournal::append(v1::AnchorEvent event) {
  uint64_t sequence = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (deleted_ || shutdown_) return last_sequence_;
    sequence = ++last_sequence_;
    event.set_sequence(sequence);
    event.set_stream_id(stream_id_);
    events_.push_back(std::move(event));
    if (events_.size() > capacity_) events_.pop_front();
  }
  appended_.notify_all();
  return sequence;
}

uint64_t EventJournal::last_sequence() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_sequence_;
}

bool EventJournal::holds_after_locked(uint64_t after) const {
  if (after > last_sequence_) return false;  // a sequence this journal never issued
  if (after == last_sequence_) return true;  // nothing missed
  return !events_.empty() && events_.front().sequence() <= after + 1;
}

bool EventJournal::can_resume_after(uint64_t after) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return holds_after_locked(after);
}

EventJournal::Read EventJournal::read_after(uint64_t after, std::chrono::milliseconds timeout,
                                            std::vector<v1::AnchorEvent>* out) const {
  std::unique_lock<std::mutex> lock(mutex_);
  appended_.wait_for(lock, timeout, [&] { return last_sequence_ > after || deleted_ || shutdown_; });
  if (shutdown_) return Read::kShutdown;
  if (last_sequence_ > after) {
    if (!holds_after_locked(after)) return Read::kFellBehind;
    // Sequences are contiguous: the event after `after` sits at a computable index.
    const size_t first = static_cast<size_t>(after + 1 - events_.front().sequence());
    out->insert(out->end(), events_.begin() + static_cast<std::ptrdiff_t>(first), events_.end());
    return Read::kEvents;
  }
  return deleted_ ? Read::kDeleted : Read::kTimeout;
}

void EventJournal::close_deleted() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    deleted_ = true;
  }
  appended_.notify_all();
}

void EventJournal::close_shutdown() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    shutdown_ = true;
  }
  appended_.notify_all();
}

}  // namespace spacevla::anchor_server
