#include "gl_context.hpp"

#include <dlfcn.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <vector>

#define EGL_EGL_PROTOTYPES 0  // every EGL entry point comes from dlsym / eglGetProcAddress
#include <EGL/egl.h>
#include <EGL/eglext.h>

namespace spacevla::sim_backend {

GlBackend parse_gl_backend(const std::string& name, const std::string& what) {
  std::string lower = name;
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return std::tolower(c); });
  if (lower == "auto") return GlBackend::kAuto;
  if (lower == "egl") return GlBackend::kEgl;
  if (lower == "osmesa") return GlBackend::kOsmesa;
  throw std::invalid_argument(what + ": '" + name + "' is not a GL backend; expected auto, egl or osmesa");
}

const char* to_string(GlBackend backend) {
  switch (backend) {
    case GlBackend::kAuto: return "auto";
    case GlBackend::kEgl: return "egl";
    case GlBackend::kOsmesa: return "osmesa";
  }
  return "?";
}

bool libegl_is_loaded() {
  for (const char* name : {"libEGL.so.1", "libEGL.so"}) {
    if (void* h = dlopen(name, RTLD_LAZY | RTLD_NOLOAD)) {
      dlclose(h);  // drops only the reference NOLOAD took
      return true;
    }
  }
  return false;
}

namespace detail {
namespace {

// The backend this process settled on with its first context (kAuto: none yet).
std::mutex g_mutex;
GlBackend g_process_backend = GlBackend::kAuto;

std::string hex(long v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "0x%lx", v);
  return buf;
}

// ---- EGL ------------------------------------------------------------------------------------------
struct EglApi {
  void* lib = nullptr;
  PFNEGLGETPROCADDRESSPROC GetProcAddress = nullptr;
  PFNEGLGETERRORPROC GetError = nullptr;
  PFNEGLQUERYSTRINGPROC QueryString = nullptr;
  PFNEGLINITIALIZEPROC Initialize = nullptr;
  PFNEGLCHOOSECONFIGPROC ChooseConfig = nullptr;
  PFNEGLBINDAPIPROC BindAPI = nullptr;
  PFNEGLCREATECONTEXTPROC CreateContext = nullptr;
  PFNEGLDESTROYCONTEXTPROC DestroyContext = nullptr;
  PFNEGLMAKECURRENTPROC MakeCurrent = nullptr;
  PFNEGLGETCURRENTCONTEXTPROC GetCurrentContext = nullptr;
  EGLDisplay display = EGL_NO_DISPLAY;  // initialised once, never terminated (contexts may outlive users)
};

EglApi g_egl;  // guarded by g_mutex until display != EGL_NO_DISPLAY, then read-only

// Loads libEGL and initialises the surfaceless display. Empty on success, else why not.
std::string load_egl_locked() {
  if (g_egl.display != EGL_NO_DISPLAY) return {};
  if (!g_egl.lib) {
    g_egl.lib = dlopen("libEGL.so.1", RTLD_NOW | RTLD_GLOBAL);
    if (!g_egl.lib) {
      const char* err = dlerror();
      return std::string("dlopen(libEGL.so.1) failed: ") + (err ? err : "?");
    }
  }
  auto sym = [](const char* name) { return dlsym(g_egl.lib, name); };
  g_egl.GetProcAddress = reinterpret_cast<PFNEGLGETPROCADDRESSPROC>(sym("eglGetProcAddress"));
  g_egl.GetError = reinterpret_cast<PFNEGLGETERRORPROC>(sym("eglGetError"));
  g_egl.QueryString = reinterpret_cast<PFNEGLQUERYSTRINGPROC>(sym("eglQueryString"));
  g_egl.Initialize = reinterpret_cast<PFNEGLINITIALIZEPROC>(sym("eglInitialize"));
  g_egl.ChooseConfig = reinterpret_cast<PFNEGLCHOOSECONFIGPROC>(sym("eglChooseConfig"));
  g_egl.BindAPI = reinterpret_cast<PFNEGLBINDAPIPROC>(sym("eglBindAPI"));
  g_egl.CreateContext = reinterpret_cast<PFNEGLCREATECONTEXTPROC>(sym("eglCreateContext"));
  g_egl.DestroyContext = reinterpret_cast<PFNEGLDESTROYCONTEXTPROC>(sym("eglDestroyContext"));
  g_egl.MakeCurrent = reinterpret_cast<PFNEGLMAKECURRENTPROC>(sym("eglMakeCurrent"));
  g_egl.GetCurrentContext = reinterpret_cast<PFNEGLGETCURRENTCONTEXTPROC>(sym("eglGetCurrentContext"));
  if (!g_egl.GetProcAddress || !g_egl.GetError || !g_egl.QueryString || !g_egl.Initialize ||
      !g_egl.ChooseConfig || !g_egl.BindAPI || !g_egl.CreateContext || !g_egl.DestroyContext ||
      !g_egl.MakeCurrent || !g_egl.GetCurrentContext) {
    return "libEGL.so.1 lacks a core EGL 1.4 entry point";
  }
  const char* client_ext = g_egl.QueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  const std::string exts = client_ext ? client_ext : "";
  if (exts.find("EGL_MESA_platform_surfaceless") == std::string::npos) {
    return "EGL client extensions lack EGL_MESA_platform_surfaceless (not Mesa's EGL?)";
  }
  auto get_platform_display =
      reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(g_egl.GetProcAddress("eglGetPlatformDisplayEXT"));
  if (!get_platform_display) return "eglGetPlatformDisplayEXT is not available";
  EGLDisplay display = get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
  if (display == EGL_NO_DISPLAY) {
    return "eglGetPlatformDisplayEXT(EGL_PLATFORM_SURFACELESS_MESA) failed, EGL error " + hex(g_egl.GetError());
  }
  EGLint major = 0, minor = 0;
  if (!g_egl.Initialize(display, &major, &minor)) {
    return "eglInitialize on the surfaceless display failed, EGL error " + hex(g_egl.GetError());
  }
  const char* dpy_ext = g_egl.QueryString(display, EGL_EXTENSIONS);
  if (!dpy_ext || std::string(dpy_ext).find("EGL_KHR_surfaceless_context") == std::string::npos) {
    return "the surfaceless display lacks EGL_KHR_surfaceless_context";
  }
  g_egl.display = display;
  return {};
}

class EglContext final : public GlContext {
 public:
  explicit EglContext(EGLContext context) : context_(context) {}
  ~EglContext() override {
    if (g_egl.GetCurrentContext() == context_) {
      g_egl.MakeCurrent(g_egl.display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    }
    g_egl.DestroyContext(g_egl.display, context_);
  }
  void make_current() override {
    if (g_egl.GetCurrentContext() == context_) return;
    if (!g_egl.MakeCurrent(g_egl.display, EGL_NO_SURFACE, EGL_NO_SURFACE, context_)) {
      throw std::runtime_error("eglMakeCurrent failed, EGL error " + hex(g_egl.GetError()));
    }
  }
  void release() override {
    if (g_egl.GetCurrentContext() == context_) {
      g_egl.MakeCurrent(g_egl.display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    }
  }
  GlBackend backend() const override { return GlBackend::kEgl; }
  void* proc_address(const char* name) const override {
    return reinterpret_cast<void*>(g_egl.GetProcAddress(name));
  }

 private:
  EGLContext context_;
};

// Empty on success (context in *out, current), else why not.
std::string try_egl_locked(std::unique_ptr<GlContext>* out) {
  if (std::string why = load_egl_locked(); !why.empty()) return why;
  const EGLint config_attribs[] = {EGL_SURFACE_TYPE,    EGL_PBUFFER_BIT, EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT,
                                   EGL_RED_SIZE,        8,               EGL_GREEN_SIZE,      8,
                                   EGL_BLUE_SIZE,       8,               EGL_ALPHA_SIZE,      8,
                                   EGL_DEPTH_SIZE,      24,              EGL_STENCIL_SIZE,    8,
                                   EGL_NONE};
  EGLConfig config = nullptr;
  EGLint n = 0;
  if (!g_egl.ChooseConfig(g_egl.display, config_attribs, &config, 1, &n) || n < 1) {
    return "eglChooseConfig found no RGBA8 / depth 24 / stencil 8 desktop-GL config, EGL error " +
           hex(g_egl.GetError());
  }
  if (!g_egl.BindAPI(EGL_OPENGL_API)) return "eglBindAPI(EGL_OPENGL_API) failed, EGL error " + hex(g_egl.GetError());
  EGLContext context = g_egl.CreateContext(g_egl.display, config, EGL_NO_CONTEXT, nullptr);
  if (context == EGL_NO_CONTEXT) return "eglCreateContext failed, EGL error " + hex(g_egl.GetError());
  auto ctx = std::make_unique<EglContext>(context);
  try {
    ctx->make_current();
  } catch (const std::exception& e) {
    return e.what();
  }
  *out = std::move(ctx);
  return {};
}

// ---- OSMesa ---------------------------------------------------------------------------------------
// Declared here so that no OSMesa header is needed at build time (GL/osmesa.h values).
using OSMesaContextHandle = void*;
using PFN_OSMesaCreateContextExt = OSMesaContextHandle (*)(unsigned format, int depth_bits, int stencil_bits,
                                                           int accum_bits, OSMesaContextHandle share);
using PFN_OSMesaMakeCurrent = unsigned char (*)(OSMesaContextHandle, void* buffer, unsigned type, int width,
                                                int height);
using PFN_OSMesaDestroyContext = void (*)(OSMesaContextHandle);
using PFN_OSMesaGetCurrentContext = OSMesaContextHandle (*)();
using PFN_OSMesaGetProcAddress = void* (*)(const char*);
constexpr unsigned kOsmesaRgba = 0x1908;      // OSMESA_RGBA == GL_RGBA
constexpr unsigned kGlUnsignedByte = 0x1401;  // GL_UNSIGNED_BYTE

struct OsmesaApi {
  void* lib = nullptr;
  PFN_OSMesaCreateContextExt CreateContextExt = nullptr;
  PFN_OSMesaMakeCurrent MakeCurrent = nullptr;
  PFN_OSMesaDestroyContext DestroyContext = nullptr;
  PFN_OSMesaGetCurrentContext GetCurrentContext = nullptr;
  PFN_OSMesaGetProcAddress GetProcAddress = nullptr;
};
OsmesaApi g_osmesa;

std::string load_osmesa_locked() {
  if (g_osmesa.lib) return {};
  std::string errors;
  for (const char* name : {"libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"}) {
    g_osmesa.lib = dlopen(name, RTLD_NOW | RTLD_GLOBAL);
    if (g_osmesa.lib) break;
    const char* err = dlerror();
    errors += std::string(errors.empty() ? "" : "; ") + (err ? err : name);
  }
  if (!g_osmesa.lib) return "dlopen(libOSMesa) failed: " + errors;
  auto sym = [](const char* name) { return dlsym(g_osmesa.lib, name); };
  g_osmesa.CreateContextExt = reinterpret_cast<PFN_OSMesaCreateContextExt>(sym("OSMesaCreateContextExt"));
  g_osmesa.MakeCurrent = reinterpret_cast<PFN_OSMesaMakeCurrent>(sym("OSMesaMakeCurrent"));
  g_osmesa.DestroyContext = reinterpret_cast<PFN_OSMesaDestroyContext>(sym("OSMesaDestroyContext"));
  g_osmesa.GetCurrentContext = reinterpret_cast<PFN_OSMesaGetCurrentContext>(sym("OSMesaGetCurrentContext"));
  g_osmesa.GetProcAddress = reinterpret_cast<PFN_OSMesaGetProcAddress>(sym("OSMesaGetProcAddress"));
  if (!g_osmesa.CreateContextExt || !g_osmesa.MakeCurrent || !g_osmesa.DestroyContext ||
      !g_osmesa.GetCurrentContext || !g_osmesa.GetProcAddress) {
    g_osmesa = OsmesaApi{};
    return "libOSMesa lacks OSMesaCreateContextExt / OSMesaMakeCurrent / OSMesaGetProcAddress";
  }
  return {};
}

class OsmesaContext final : public GlContext {
 public:
  OsmesaContext(OSMesaContextHandle context, int width, int height)
      : context_(context), width_(width), height_(height),
        buffer_(static_cast<size_t>(width) * height * 4) {}
  ~OsmesaContext() override { g_osmesa.DestroyContext(context_); }
  void make_current() override {
    if (g_osmesa.GetCurrentContext() == context_) return;
    if (!g_osmesa.MakeCurrent(context_, buffer_.data(), kGlUnsignedByte, width_, height_)) {
      throw std::runtime_error("OSMesaMakeCurrent failed");
    }
  }
  void release() override {
    if (g_osmesa.GetCurrentContext() == context_) g_osmesa.MakeCurrent(nullptr, nullptr, 0, 0, 0);
  }
  GlBackend backend() const override { return GlBackend::kOsmesa; }
  void* proc_address(const char* name) const override { return g_osmesa.GetProcAddress(name); }

 private:
  OSMesaContextHandle context_;
  int width_, height_;
  std::vector<unsigned char> buffer_;  // the window-system buffer OSMesa wants; MuJoCo draws to an FBO
};

std::string try_osmesa_locked(int width, int height, std::unique_ptr<GlContext>* out) {
  if (libegl_is_loaded()) {
    return "libEGL is already loaded in this process, and MuJoCo's GL loader then takes eglGetProcAddress "
           "instead of OSMesa's (docs/DESIGN.md §8); use OSMesa in a process that never loads libEGL";
  }
  if (std::string why = load_osmesa_locked(); !why.empty()) return why;
  OSMesaContextHandle context = g_osmesa.CreateContextExt(kOsmesaRgba, 24, 8, 0, nullptr);
  if (!context) return "OSMesaCreateContextExt(OSMESA_RGBA, depth 24, stencil 8) failed";
  auto ctx = std::make_unique<OsmesaContext>(context, width, height);
  try {
    ctx->make_current();
  } catch (const std::exception& e) {
    return e.what();
  }
  *out = std::move(ctx);
  return {};
}

}  // namespace

std::unique_ptr<GlContext> make_gl_context(GlBackend requested, int width, int height) {
  std::lock_guard<std::mutex> lock(g_mutex);
  std::unique_ptr<GlContext> ctx;
  if (g_process_backend != GlBackend::kAuto) {
    if (requested != GlBackend::kAuto && requested != g_process_backend) {
      throw std::runtime_error(std::string("GL backend '") + to_string(requested) +
                               "' requested, but this process already renders with '" +
                               to_string(g_process_backend) +
                               "' (MuJoCo loads GL entry points per process; one backend per process)");
    }
    requested = g_process_backend;
  }
  std::ostringstream tried;
  if (requested == GlBackend::kAuto || requested == GlBackend::kEgl) {
    const std::string why = try_egl_locked(&ctx);
    if (ctx) {
      g_process_backend = GlBackend::kEgl;
      return ctx;
    }
    tried << "egl (surfaceless Mesa platform): " << why;
    // Unload libEGL again when no EGL display is in use, so that OSMesa stays possible.
    if (g_egl.display == EGL_NO_DISPLAY && g_egl.lib) {
      dlclose(g_egl.lib);
      g_egl = EglApi{};
    }
  }
  if (requested == GlBackend::kAuto || requested == GlBackend::kOsmesa) {
    const std::string why = try_osmesa_locked(width, height, &ctx);
    if (ctx) {
      g_process_backend = GlBackend::kOsmesa;
      return ctx;
    }
    tried << (tried.tellp() > 0 ? "; " : "") << "osmesa: " << why;
  }
  throw std::runtime_error(std::string("no headless GL context (backend '") + to_string(requested) +
                           "'; set SPACEVLA_GL=egl|osmesa to choose). Tried " + tried.str());
}

}  // namespace detail
}  // namespace spacevla::sim_backend
