// Headless GL contexts (EGL surfaceless, OSMesa), loaded with dlopen at run time. Internal to
// spacevla_sim_render; see renderer.hpp for the selection rules.
#pragma once

#include <memory>
#include <string>

#include "spacevla/sim_backend/renderer.hpp"

namespace spacevla::sim_backend::detail {

class GlContext {
 public:
  virtual ~GlContext() = default;
  virtual void make_current() = 0;  // throws std::runtime_error when the context cannot be made current
  // Un-binds the context from the calling thread, so that the next call may come from another thread
  // (a gRPC server runs each call on whichever pool thread is free).
  virtual void release() = 0;
  virtual GlBackend backend() const = 0;
  virtual void* proc_address(const char* name) const = 0;
};

// Current on the calling thread for one scope: made current on entry, released on exit.
class CurrentContext {
 public:
  explicit CurrentContext(GlContext& gl) : gl_(gl) { gl_.make_current(); }
  ~CurrentContext() { gl_.release(); }
  CurrentContext(const CurrentContext&) = delete;
  CurrentContext& operator=(const CurrentContext&) = delete;

 private:
  GlContext& gl_;
};

// `requested` after the SPACEVLA_GL override; kAuto tries EGL then OSMesa. Throws std::runtime_error
// naming every backend tried and why it failed. The context is current on return.
std::unique_ptr<GlContext> make_gl_context(GlBackend requested, int width, int height);

}  // namespace spacevla::sim_backend::detail
