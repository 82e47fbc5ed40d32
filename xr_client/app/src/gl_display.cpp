#include "gl_display.hpp"

#define EGL_NO_X11 1
#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <GL/gl.h>
#include <GL/glx.h>
#include <X11/Xlib.h>
#define XR_USE_GRAPHICS_API_OPENGL 1
#define XR_USE_PLATFORM_XLIB 1
#define XR_USE_PLATFORM_EGL 1
#include <openxr/openxr.h>
#include <openxr/openxr_platform.h>

#include <opencv2/core.hpp>

#include <dlfcn.h>

#include <cstdio>
#include <cstdlib>
#include <stdexcept>

namespace spacevla::xr_client {

void XrGlContext::read_version() {
  const char* version = reinterpret_cast<const char*>(glGetString(GL_VERSION));
  const char* renderer = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
  if (!version || std::sscanf(version, "%d.%d", &major_, &minor_) != 2) {
    throw std::runtime_error("the GL context reports no GL_VERSION");
  }
  renderer_ = std::string(renderer ? renderer : "?") + ", GL " + version;
}

namespace {

// libEGL, opened only when an EGL session is asked for: a process that has mapped libEGL cannot use
// an OSMesa renderer any more (MuJoCo's GL loader then takes eglGetProcAddress; docs/DESIGN.md §8), so
// linking it would take the renderer's OSMesa fallback away from every program that links the client.
struct Egl {
  decltype(&::eglGetProcAddress) GetProcAddress = nullptr;
  decltype(&::eglGetDisplay) GetDisplay = nullptr;
  decltype(&::eglInitialize) Initialize = nullptr;
  decltype(&::eglBindAPI) BindAPI = nullptr;
  decltype(&::eglChooseConfig) ChooseConfig = nullptr;
  decltype(&::eglCreateContext) CreateContext = nullptr;
  decltype(&::eglDestroyContext) DestroyContext = nullptr;
  decltype(&::eglMakeCurrent) MakeCurrent = nullptr;
  decltype(&::eglGetCurrentContext) GetCurrentContext = nullptr;
  decltype(&::eglGetError) GetError = nullptr;
};

const Egl& egl() {
  static const Egl loaded = [] {
    Egl e;
    void* lib = dlopen("libEGL.so.1", RTLD_NOW | RTLD_GLOBAL);
    if (!lib) throw std::runtime_error(std::string("libEGL.so.1 could not be loaded (") + dlerror() +
                                       "); install libegl1 and Mesa's EGL (libegl-mesa0), or use --gl-binding xlib");
    auto sym = [lib](auto& fn, const char* name) {
      fn = reinterpret_cast<std::remove_reference_t<decltype(fn)>>(dlsym(lib, name));
      if (!fn) throw std::runtime_error(std::string("libEGL.so.1 has no ") + name);
    };
    sym(e.GetProcAddress, "eglGetProcAddress");
    sym(e.GetDisplay, "eglGetDisplay");
    sym(e.Initialize, "eglInitialize");
    sym(e.BindAPI, "eglBindAPI");
    sym(e.ChooseConfig, "eglChooseConfig");
    sym(e.CreateContext, "eglCreateContext");
    sym(e.DestroyContext, "eglDestroyContext");
    sym(e.MakeCurrent, "eglMakeCurrent");
    sym(e.GetCurrentContext, "eglGetCurrentContext");
    sym(e.GetError, "eglGetError");
    return e;
  }();
  return loaded;
}

std::string egl_error() {
  char buf[32];
  std::snprintf(buf, sizeof buf, "EGL error 0x%04x", egl().GetError());
  return buf;
}

class EglContext final : public XrGlContext {
 public:
  EglContext() {
    auto get_platform_display =
        reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(egl().GetProcAddress("eglGetPlatformDisplayEXT"));
    if (get_platform_display) display_ = get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
    if (display_ == EGL_NO_DISPLAY) display_ = egl().GetDisplay(EGL_DEFAULT_DISPLAY);
    EGLint major = 0, minor = 0;
    if (display_ == EGL_NO_DISPLAY || !egl().Initialize(display_, &major, &minor)) {
      throw std::runtime_error("no EGL display for the XR_MNDX_egl_enable binding (" + egl_error() +
                               "); install Mesa's EGL (libegl-mesa0) or use --gl-binding xlib with an X display");
    }
    if (!egl().BindAPI(EGL_OPENGL_API)) throw std::runtime_error("eglBindAPI(EGL_OPENGL_API) failed: " + egl_error());
    const EGLint attrs[] = {EGL_SURFACE_TYPE,    EGL_PBUFFER_BIT, EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_RED_SIZE, 8,
                            EGL_GREEN_SIZE,      8,               EGL_BLUE_SIZE,       8,              EGL_NONE};
    EGLint n = 0;
    if (!egl().ChooseConfig(display_, attrs, &config_, 1, &n) || n < 1) {
      throw std::runtime_error("no EGL config with desktop GL (" + egl_error() + ")");
    }
    context_ = egl().CreateContext(display_, config_, EGL_NO_CONTEXT, nullptr);
    if (context_ == EGL_NO_CONTEXT) throw std::runtime_error("eglCreateContext failed: " + egl_error());
    binding_.type = XR_TYPE_GRAPHICS_BINDING_EGL_MNDX;
    binding_.next = nullptr;
    binding_.getProcAddress = egl().GetProcAddress;
    binding_.display = display_;
    binding_.config = config_;
    binding_.context = context_;
    make_current();
    read_version();
  }
  // The display is never eglTerminate'd: EGL displays are one per process and platform, shared with the
  // headset view's renderer context (terminating would pull its context away).
  ~EglContext() override {
    if (context_ != EGL_NO_CONTEXT) {
      if (egl().GetCurrentContext() == context_) egl().MakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
      egl().DestroyContext(display_, context_);
    }
  }
  void make_current() override {
    if (!egl().MakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, context_)) {
      throw std::runtime_error("eglMakeCurrent failed for the XR GL context: " + egl_error());
    }
  }
  void release() override { egl().MakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT); }
  const void* binding() const override { return &binding_; }
  GlBindingKind kind() const override { return GlBindingKind::kEgl; }

 private:
  EGLDisplay display_ = EGL_NO_DISPLAY;
  EGLConfig config_ = nullptr;
  EGLContext context_ = EGL_NO_CONTEXT;
  XrGraphicsBindingEGLMNDX binding_{};
};

class GlxContext final : public XrGlContext {
 public:
  GlxContext() {
    const char* name = std::getenv("DISPLAY");
    display_ = XOpenDisplay(nullptr);
    if (!display_) {
      throw std::runtime_error(std::string("cannot open the X display '") + (name ? name : "") +
                               "' for the Xlib (GLX) binding: set DISPLAY (headless: `Xvfb :99 & export DISPLAY=:99`), "
                               "or use --gl-binding egl with a runtime that offers XR_MNDX_egl_enable");
    }
    const int attrs[] = {GLX_X_RENDERABLE, True, GLX_DRAWABLE_TYPE, GLX_PBUFFER_BIT, GLX_RENDER_TYPE, GLX_RGBA_BIT,
                         GLX_RED_SIZE, 8, GLX_GREEN_SIZE, 8, GLX_BLUE_SIZE, 8, GLX_DEPTH_SIZE, 24, None};
    int n = 0;
    GLXFBConfig* configs = glXChooseFBConfig(display_, DefaultScreen(display_), attrs, &n);
    if (!configs || n < 1) {
      XCloseDisplay(display_);
      throw std::runtime_error("the X display offers no GLX 1.3 RGBA config with a pbuffer (is GLX enabled?)");
    }
    config_ = configs[0];
    XFree(configs);
    XVisualInfo* visual = glXGetVisualFromFBConfig(display_, config_);
    const uint32_t visual_id = visual ? static_cast<uint32_t>(visual->visualid) : 0;
    if (visual) XFree(visual);
    const int pbuffer_attrs[] = {GLX_PBUFFER_WIDTH, 16, GLX_PBUFFER_HEIGHT, 16, None};
    pbuffer_ = glXCreatePbuffer(display_, config_, pbuffer_attrs);
    context_ = glXCreateNewContext(display_, config_, GLX_RGBA_TYPE, nullptr, True);
    if (!pbuffer_ || !context_) {
      throw std::runtime_error("glXCreatePbuffer / glXCreateNewContext failed on the X display");
    }
    binding_.type = XR_TYPE_GRAPHICS_BINDING_OPENGL_XLIB_KHR;
    binding_.next = nullptr;
    binding_.xDisplay = display_;
    binding_.visualid = visual_id;
    binding_.glxFBConfig = config_;
    binding_.glxDrawable = pbuffer_;
    binding_.glxContext = context_;
    make_current();
    read_version();
  }
  ~GlxContext() override {
    if (glXGetCurrentContext() == context_) glXMakeContextCurrent(display_, None, None, nullptr);
    if (context_) glXDestroyContext(display_, context_);
    if (pbuffer_) glXDestroyPbuffer(display_, pbuffer_);
    XCloseDisplay(display_);
  }
  void make_current() override {
    if (!glXMakeContextCurrent(display_, pbuffer_, pbuffer_, context_)) {
      throw std::runtime_error("glXMakeContextCurrent failed for the XR GL context");
    }
  }
  void release() override { glXMakeContextCurrent(display_, None, None, nullptr); }
  const void* binding() const override { return &binding_; }
  GlBindingKind kind() const override { return GlBindingKind::kXlib; }

 private:
  Display* display_ = nullptr;
  GLXFBConfig config_ = nullptr;
  GLXPbuffer pbuffer_ = 0;
  GLXContext context_ = nullptr;
  XrGraphicsBindingOpenGLXlibKHR binding_{};
};

}  // namespace

std::unique_ptr<XrGlContext> XrGlContext::create(GlBindingKind kind) {
  if (kind == GlBindingKind::kEgl) return std::make_unique<EglContext>();
  return std::make_unique<GlxContext>();
}

void upload_rgb_top_down(uint32_t texture, const cv::Mat3b& top_down, cv::Mat3b* scratch) {
  cv::flip(top_down, *scratch, 0);  // about the x axis: the bottom row first
  GLint previous = 0, unpack = 4;
  glGetIntegerv(GL_TEXTURE_BINDING_2D, &previous);
  glGetIntegerv(GL_UNPACK_ALIGNMENT, &unpack);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glBindTexture(GL_TEXTURE_2D, texture);
  glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, top_down.cols, top_down.rows, GL_RGB, GL_UNSIGNED_BYTE, scratch->data);
  glBindTexture(GL_TEXTURE_2D, static_cast<GLuint>(previous));
  glPixelStorei(GL_UNPACK_ALIGNMENT, unpack);
}

}  // namespace spacevla::xr_client
