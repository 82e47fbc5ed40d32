// EventJournal: one scene's change history, the source of its WatchAnchors streams.
//
// Every change event of a scene gets the next sequence number (1, 2, 3, ... within one journal) and
// the journal's stream_id; the most recent `capacity` events are kept. Writers append while holding
// their scene's mutex, so the journal's order is the order in which changes were committed, and a
// snapshot taken under the same mutex reflects exactly the events up to last_sequence().
//
// Readers wait on a condition variable: an appended event wakes them at once (nothing is found by
// polling). A reader that asks for events the journal no longer holds is told so (kFellBehind) and
// must take a fresh snapshot; a closed journal (scene deleted, server shutting down) still hands
// out every event appended before the close, then reports why it closed.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <string>
#include <vector>

#include "spacevla/v1/anchor.pb.h"

namespace spacevla::anchor_server {

class EventJournal {
 public:
  enum class Read {
    kEvents,      // *out received one or more events
    kTimeout,     // nothing new within the timeout
    kFellBehind,  // events after `after` were dropped: take a new snapshot
    kDeleted,     // the scene was deleted and every event before that was read
    kShutdown,    // the server is shutting down
  };

  EventJournal(std::string stream_id, size_t capacity);

  // Numbers the event (sequence, stream_id), keeps it, wakes readers; returns its sequence.
  // Events appended after close() are dropped.
  uint64_t append(v1::AnchorEvent event);
  uint64_t last_sequence() const;
  const std::string& stream_id() const { return stream_id_; }
  // True when a reader that applied everything up to `after` can continue without a snapshot.
  bool can_resume_after(uint64_t after) const;

  // Appends to *out the events after `after`, waiting up to `timeout` for the first one.
  Read read_after(uint64_t after, std::chrono::milliseconds timeout, std::vector<v1::AnchorEvent>* out) const;

  void close_deleted();   // DeleteScene, after its DELETED events
  void close_shutdown();  // AnchorEngine::Shutdown

 private:
  bool holds_after_locked(uint64_t after) const;

  const std::string stream_id_;
  const size_t capacity_;
  mutable std::mutex mutex_;
  mutable std::condition_variable appended_;
  std::deque<v1::AnchorEvent> events_;  // sequences first_sequence_ .. last_sequence_
  uint64_t last_sequence_ = 0;
  bool deleted_ = false;
  bool shutdown_ = false;
};

}  // namespace spacevla::anchor_server
