// The simulated headset's side of XR_KHR_opengl_enable: the application's GL context, as its graphics
// binding names it, and the few GL calls a compositor makes in it (swapchain textures, reading back
// what was submitted). Two bindings: XrGraphicsBindingOpenGLXlibKHR (GLX, e.g. under Xvfb) and
// XrGraphicsBindingEGLMNDX (XR_MNDX_egl_enable: EGL, no window system). GL entry points are resolved
// through the binding's own proc-address function (glXGetProcAddressARB from the libGL the
// application already mapped, or the binding's eglGetProcAddress), so the runtime links no GL library.
//
// Threading (XR_KHR_opengl_enable): the application may have the context current on the thread
// calling the runtime, and must not have it current on any other. Every GL use here runs in
// with_context(), which makes the context current when it is not and restores what was current after.
#pragma once

#include <openxr/openxr.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace spacevla::sim_headset {

// GL values the runtime uses (from GL/gl.h / glext.h; no GL header is needed to build the runtime).
inline constexpr int64_t kGlRgba8 = 0x8058;        // GL_RGBA8
inline constexpr int64_t kGlSrgb8Alpha8 = 0x8C43;  // GL_SRGB8_ALPHA8

struct GlFunctions;

class GlBinding {
 public:
  virtual ~GlBinding();
  // From the binding structs' fields (void* so this header needs neither X11 nor EGL headers).
  // Null and a message when the binding cannot be used (missing handles, no libGL, no entry points).
  static std::unique_ptr<GlBinding> xlib(void* x_display, uint64_t glx_drawable, void* glx_context, std::string* error);
  static std::unique_ptr<GlBinding> egl(void* get_proc_address, void* egl_display, void* egl_context,
                                        std::string* error);

  // `count` RGBA textures of `format` (kGlRgba8 | kGlSrgb8Alpha8), width x height, no mipmaps. Empty and
  // a message on a GL error.
  std::vector<uint32_t> create_textures(int count, int64_t format, uint32_t width, uint32_t height, std::string* error);
  void delete_textures(const std::vector<uint32_t>& textures);
  // The rectangle (x, y from the image's BOTTOM-LEFT, OpenXR's origin for GL swapchains) of `texture`
  // as RGBA8 rows TOP row first (image order), into `rgba` (w * h * 4 bytes). False and a message on error.
  bool read_rgba(uint32_t texture, uint32_t texture_width, uint32_t texture_height, int32_t x, int32_t y, int32_t w,
                 int32_t h, std::vector<uint8_t>* rgba, std::string* error);
  const std::string& kind() const { return kind_; }

 protected:
  explicit GlBinding(std::string kind);
  // Runs `fn` with the application's context current on this thread; false and a message when it
  // cannot be made current.
  bool with_context(const std::function<void(const GlFunctions&)>& fn, std::string* error);
  virtual bool context_is_current() = 0;
  virtual bool make_current(std::string* error) = 0;  // remembers what was current
  virtual void restore() = 0;
  bool load_gl(void* (*get)(const char*), std::string* error);

  std::string kind_;
  std::unique_ptr<GlFunctions> gl_;
};

// The graphics binding in an XrSessionCreateInfo next chain. No binding: binding null, result
// XR_SUCCESS. An Xlib or EGL binding whose extension is enabled (xlib_enabled: XR_KHR_opengl_enable;
// egl_enabled: XR_MNDX_egl_enable as well): the binding, or XR_ERROR_GRAPHICS_DEVICE_INVALID and a
// message when its handles are unusable. Any other binding (Xcb, Wayland, another API's, or one whose
// extension is not enabled): XR_ERROR_GRAPHICS_DEVICE_INVALID and a message naming it.
struct SessionBinding {
  std::unique_ptr<GlBinding> binding;
  XrResult result = XR_SUCCESS;
  std::string message;
};
SessionBinding binding_from_chain(const void* next, bool xlib_enabled, bool egl_enabled);

// Writes `rgba` (width x height RGBA8, top row first) as an 8-bit RGB PNG (libpng). False and a message
// on an I/O error.
bool write_png_rgb(const std::string& path, const std::vector<uint8_t>& rgba, int width, int height,
                   std::string* error);

}  // namespace spacevla::sim_headset
