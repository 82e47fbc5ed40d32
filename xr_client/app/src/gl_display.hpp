// The XR client's own GL context for an XR_KHR_opengl_enable session, and the graphics binding that
// hands it to the runtime:
//   egl:  XR_MNDX_egl_enable, an EGL context on Mesa's surfaceless platform: no window system, what
//         Monado and the simulated headset take, and what runs in CI;
//   xlib: a GLX context (with a 16x16 pbuffer as its drawable) on the X display $DISPLAY, the Linux
//         binding SteamVR takes; under Xvfb without a screen.
// X11, GLX and EGL headers stay in gl_display.cpp.
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace spacevla::xr_client {

enum class GlBindingKind { kEgl, kXlib };

class XrGlContext {
 public:
  // Throws std::runtime_error with a message that says what to fix (no X display, no EGL, ...). The
  // context is current on return.
  static std::unique_ptr<XrGlContext> create(GlBindingKind kind);
  virtual ~XrGlContext() = default;
  virtual void make_current() = 0;  // throws std::runtime_error
  virtual void release() = 0;
  // The XrGraphicsBinding{OpenGLXlibKHR,EGLMNDX} to chain into XrSessionCreateInfo::next.
  virtual const void* binding() const = 0;
  virtual GlBindingKind kind() const = 0;
  // GL_VERSION as (major, minor) and GL_RENDERER, read with the context current.
  int version_major() const { return major_; }
  int version_minor() const { return minor_; }
  const std::string& renderer() const { return renderer_; }

 protected:
  void read_version();  // with the context current
  int major_ = 0, minor_ = 0;
  std::string renderer_;
};

// Uploads `top_down` (RGB8, top row first) into `texture` (an RGBA8 / SRGB8_ALPHA8 swapchain image of
// the same size): GL textures are bottom-up (OpenXR's origin for GL swapchains is the bottom-left), so
// the rows are flipped here, into `scratch`. The context must be current.
void upload_rgb_top_down(uint32_t texture, const cv::Mat3b& top_down, cv::Mat3b* scratch);

}  // namespace spacevla::xr_client
