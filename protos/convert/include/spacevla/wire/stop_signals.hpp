// SIGINT / SIGTERM as a clean stop for the server binaries. Construct it first thing in main, before
// any thread starts (it blocks both signals, and threads inherit the mask), then call wait() on a
// thread of your own and shut the server down when it returns.
#pragma once

#include <pthread.h>
#include <signal.h>

namespace spacevla::wire {

class StopSignals {
 public:
  StopSignals() {
    sigemptyset(&signals_);
    sigaddset(&signals_, SIGINT);
    sigaddset(&signals_, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &signals_, nullptr);
  }
  // Blocks until SIGINT or SIGTERM arrives; returns its number.
  int wait() const {
    int sig = 0;
    sigwait(&signals_, &sig);
    return sig;
  }

 private:
  sigset_t signals_;
};

}  // namespace spacevla::wire
