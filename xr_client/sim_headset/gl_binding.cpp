#include "gl_binding.hpp"

// The binding structs only: X11 and EGL types, no X11 or EGL library (EGL_NO_X11 keeps Mesa's
// eglplatform.h from pulling Xlib in a second time).
#define EGL_NO_X11 1
#include <EGL/egl.h>
#include <GL/glx.h>
#include <X11/Xlib.h>
#define XR_USE_GRAPHICS_API_OPENGL 1
#define XR_USE_PLATFORM_XLIB 1
#define XR_USE_PLATFORM_EGL 1
#include <openxr/openxr_platform.h>

#include <dlfcn.h>
#include <png.h>

#include <cstdio>
#include <cstring>

namespace spacevla::sim_headset {

namespace {
// GL enums (GL/gl.h).
constexpr unsigned kGlTexture2d = 0x0DE1, kGlTextureBinding2d = 0x8069, kGlRgba = 0x1908, kGlUnsignedByte = 0x1401;
constexpr unsigned kGlTextureMinFilter = 0x2801, kGlTextureMagFilter = 0x2800, kGlLinear = 0x2601;
constexpr unsigned kGlPackAlignment = 0x0D05, kGlTextureMaxLevel = 0x813D, kGlNoError = 0;
}  // namespace

struct GlFunctions {
  void (*GenTextures)(int, unsigned*) = nullptr;
  void (*DeleteTextures)(int, const unsigned*) = nullptr;
  void (*BindTexture)(unsigned, unsigned) = nullptr;
  void (*TexImage2D)(unsigned, int, int, int, int, int, unsigned, unsigned, const void*) = nullptr;
  void (*TexParameteri)(unsigned, unsigned, int) = nullptr;
  void (*GetTexImage)(unsigned, int, unsigned, unsigned, void*) = nullptr;
  void (*GetIntegerv)(unsigned, int*) = nullptr;
  void (*PixelStorei)(unsigned, int) = nullptr;
  unsigned (*GetError)() = nullptr;
};

GlBinding::GlBinding(std::string kind) : kind_(std::move(kind)), gl_(std::make_unique<GlFunctions>()) {}
GlBinding::~GlBinding() = default;

bool GlBinding::load_gl(void* (*get)(const char*), std::string* error) {
  GlFunctions& g = *gl_;
  bool ok = true;
  auto load = [&](auto& fn, const char* name) {
    fn = reinterpret_cast<std::remove_reference_t<decltype(fn)>>(get(name));
    if (!fn) {
      ok = false;
      *error = std::string("the GL entry point ") + name + " could not be resolved through the " + kind_ + " binding";
    }
  };
  load(g.GenTextures, "glGenTextures");
  load(g.DeleteTextures, "glDeleteTextures");
  load(g.BindTexture, "glBindTexture");
  load(g.TexImage2D, "glTexImage2D");
  load(g.TexParameteri, "glTexParameteri");
  load(g.GetTexImage, "glGetTexImage");
  load(g.GetIntegerv, "glGetIntegerv");
  load(g.PixelStorei, "glPixelStorei");
  load(g.GetError, "glGetError");
  return ok;
}

bool GlBinding::with_context(const std::function<void(const GlFunctions&)>& fn, std::string* error) {
  const bool was_current = context_is_current();
  if (!was_current && !make_current(error)) return false;
  fn(*gl_);
  if (!was_current) restore();
  return true;
}

std::vector<uint32_t> GlBinding::create_textures(int count, int64_t format, uint32_t width, uint32_t height,
                                                 std::string* error) {
  std::vector<uint32_t> out;
  const bool ran = with_context(
      [&](const GlFunctions& g) {
        while (g.GetError() != kGlNoError) {
        }
        int previous = 0;
        g.GetIntegerv(kGlTextureBinding2d, &previous);
        std::vector<unsigned> names(static_cast<size_t>(count));
        g.GenTextures(count, names.data());
        for (unsigned t : names) {
          g.BindTexture(kGlTexture2d, t);
          g.TexImage2D(kGlTexture2d, 0, static_cast<int>(format), static_cast<int>(width), static_cast<int>(height), 0,
                       kGlRgba, kGlUnsignedByte, nullptr);
          g.TexParameteri(kGlTexture2d, kGlTextureMinFilter, kGlLinear);
          g.TexParameteri(kGlTexture2d, kGlTextureMagFilter, kGlLinear);
          g.TexParameteri(kGlTexture2d, kGlTextureMaxLevel, 0);
        }
        g.BindTexture(kGlTexture2d, static_cast<unsigned>(previous));
        const unsigned e = g.GetError();
        if (e != kGlNoError) {
          char buf[96];
          std::snprintf(buf, sizeof buf, "glTexImage2D failed for the swapchain textures (GL error 0x%04x)", e);
          *error = buf;
          g.DeleteTextures(count, names.data());
          return;
        }
        out.assign(names.begin(), names.end());
      },
      error);
  if (!ran) out.clear();
  return out;
}

void GlBinding::delete_textures(const std::vector<uint32_t>& textures) {
  if (textures.empty()) return;
  std::string ignored;
  with_context(
      [&](const GlFunctions& g) {
        std::vector<unsigned> names(textures.begin(), textures.end());
        g.DeleteTextures(static_cast<int>(names.size()), names.data());
      },
      &ignored);
}

bool GlBinding::read_rgba(uint32_t texture, uint32_t texture_width, uint32_t texture_height, int32_t x, int32_t y,
                          int32_t w, int32_t h, std::vector<uint8_t>* rgba, std::string* error) {
  std::vector<uint8_t> full(static_cast<size_t>(texture_width) * texture_height * 4);
  bool ok = false;
  const bool ran = with_context(
      [&](const GlFunctions& g) {
        while (g.GetError() != kGlNoError) {
        }
        int previous = 0, pack = 4;
        g.GetIntegerv(kGlTextureBinding2d, &previous);
        g.GetIntegerv(kGlPackAlignment, &pack);
        g.PixelStorei(kGlPackAlignment, 1);
        g.BindTexture(kGlTexture2d, texture);
        g.GetTexImage(kGlTexture2d, 0, kGlRgba, kGlUnsignedByte, full.data());
        g.BindTexture(kGlTexture2d, static_cast<unsigned>(previous));
        g.PixelStorei(kGlPackAlignment, pack);
        const unsigned e = g.GetError();
        if (e != kGlNoError) {
          char buf[96];
          std::snprintf(buf, sizeof buf, "glGetTexImage failed (GL error 0x%04x)", e);
          *error = buf;
          return;
        }
        ok = true;
      },
      error);
  if (!ran || !ok) return false;
  // GL rows run bottom-up; the rectangle's bottom row is texture row y.
  rgba->resize(static_cast<size_t>(w) * h * 4);
  for (int32_t r = 0; r < h; ++r) {
    const int32_t src_row = y + (h - 1 - r);
    std::memcpy(rgba->data() + static_cast<size_t>(r) * w * 4,
                full.data() + (static_cast<size_t>(src_row) * texture_width + x) * 4, static_cast<size_t>(w) * 4);
  }
  return true;
}

// ---- GLX ----------------------------------------------------------------------------------------------

namespace {

class XlibBinding final : public GlBinding {
 public:
  XlibBinding() : GlBinding("Xlib (GLX)") {}
  ~XlibBinding() override {
    if (libgl_) dlclose(libgl_);
  }

  bool init(void* display, uint64_t drawable, void* context, std::string* error) {
    display_ = display;
    drawable_ = drawable;
    context_ = context;
    // The application has libGL mapped already (it made the GLX context); take its functions.
    libgl_ = dlopen("libGL.so.1", RTLD_LAZY | RTLD_LOCAL);
    if (!libgl_) {
      *error = std::string("libGL.so.1 could not be loaded for the GLX binding: ") + dlerror();
      return false;
    }
    get_proc_ = reinterpret_cast<void* (*)(const unsigned char*)>(dlsym(libgl_, "glXGetProcAddressARB"));
    get_current_ = reinterpret_cast<void* (*)()>(dlsym(libgl_, "glXGetCurrentContext"));
    get_display_ = reinterpret_cast<void* (*)()>(dlsym(libgl_, "glXGetCurrentDisplay"));
    get_draw_ = reinterpret_cast<uint64_t (*)()>(dlsym(libgl_, "glXGetCurrentDrawable"));
    get_read_ = reinterpret_cast<uint64_t (*)()>(dlsym(libgl_, "glXGetCurrentReadDrawable"));
    make_current_ = reinterpret_cast<int (*)(void*, uint64_t, uint64_t, void*)>(dlsym(libgl_, "glXMakeContextCurrent"));
    if (!get_proc_ || !get_current_ || !get_display_ || !get_draw_ || !get_read_ || !make_current_) {
      *error = "libGL.so.1 lacks the GLX 1.3 entry points the binding needs";
      return false;
    }
    g_get_proc = get_proc_;
    return load_gl([](const char* name) { return reinterpret_cast<void*>(g_get_proc(reinterpret_cast<const unsigned char*>(name))); },
                   error);
  }

 protected:
  bool context_is_current() override { return get_current_() == context_; }
  bool make_current(std::string* error) override {
    prev_display_ = get_display_();
    prev_context_ = get_current_();
    prev_draw_ = get_draw_();
    prev_read_ = get_read_();
    if (!make_current_(display_, drawable_, drawable_, context_)) {
      *error = "glXMakeContextCurrent failed for the session's GLX context (is it current on another thread?)";
      return false;
    }
    return true;
  }
  void restore() override {
    make_current_(prev_display_ ? prev_display_ : display_, prev_draw_, prev_read_, prev_context_);
  }

 private:
  static inline void* (*g_get_proc)(const unsigned char*) = nullptr;
  void* libgl_ = nullptr;
  void* display_ = nullptr;
  uint64_t drawable_ = 0;
  void* context_ = nullptr;
  void* (*get_proc_)(const unsigned char*) = nullptr;
  void* (*get_current_)() = nullptr;
  void* (*get_display_)() = nullptr;
  uint64_t (*get_draw_)() = nullptr;
  uint64_t (*get_read_)() = nullptr;
  int (*make_current_)(void*, uint64_t, uint64_t, void*) = nullptr;
  void* prev_display_ = nullptr;
  void* prev_context_ = nullptr;
  uint64_t prev_draw_ = 0, prev_read_ = 0;
};

// ---- EGL ----------------------------------------------------------------------------------------------

class EglBinding final : public GlBinding {
 public:
  EglBinding() : GlBinding("EGL (XR_MNDX_egl_enable)") {}

  bool init(void* get_proc_address, void* display, void* context, std::string* error) {
    get_proc_ = reinterpret_cast<void* (*)(const char*)>(get_proc_address);
    display_ = display;
    context_ = context;
    // EGL 1.5 / EGL_KHR_get_all_proc_addresses: eglGetProcAddress resolves core EGL and GL functions.
    get_current_ = reinterpret_cast<void* (*)()>(get_proc_("eglGetCurrentContext"));
    get_display_ = reinterpret_cast<void* (*)()>(get_proc_("eglGetCurrentDisplay"));
    get_surface_ = reinterpret_cast<void* (*)(int)>(get_proc_("eglGetCurrentSurface"));
    make_current_ = reinterpret_cast<unsigned (*)(void*, void*, void*, void*)>(get_proc_("eglMakeCurrent"));
    if (!get_current_ || !get_display_ || !get_surface_ || !make_current_) {
      *error = "the binding's getProcAddress does not resolve eglGetCurrentContext / eglMakeCurrent";
      return false;
    }
    g_get_proc = get_proc_;
    return load_gl([](const char* name) { return g_get_proc(name); }, error);
  }

 protected:
  bool context_is_current() override { return get_current_() == context_; }
  bool make_current(std::string* error) override {
    constexpr int kDraw = 0x3059, kRead = 0x305A;  // EGL_DRAW, EGL_READ
    prev_display_ = get_display_();
    prev_context_ = get_current_();
    prev_draw_ = get_surface_(kDraw);
    prev_read_ = get_surface_(kRead);
    if (!make_current_(display_, nullptr, nullptr, context_)) {  // surfaceless (EGL_KHR_surfaceless_context)
      *error = "eglMakeCurrent failed for the session's EGL context (is it current on another thread?)";
      return false;
    }
    return true;
  }
  void restore() override {
    if (prev_display_) {
      make_current_(prev_display_, prev_draw_, prev_read_, prev_context_);
    } else {
      make_current_(display_, nullptr, nullptr, nullptr);
    }
  }

 private:
  static inline void* (*g_get_proc)(const char*) = nullptr;
  void* (*get_proc_)(const char*) = nullptr;
  void* display_ = nullptr;
  void* context_ = nullptr;
  void* (*get_current_)() = nullptr;
  void* (*get_display_)() = nullptr;
  void* (*get_surface_)(int) = nullptr;
  unsigned (*make_current_)(void*, void*, void*, void*) = nullptr;
  void *prev_display_ = nullptr, *prev_context_ = nullptr, *prev_draw_ = nullptr, *prev_read_ = nullptr;
};

}  // namespace

std::unique_ptr<GlBinding> GlBinding::xlib(void* x_display, uint64_t glx_drawable, void* glx_context,
                                           std::string* error) {
  if (!x_display || !glx_drawable || !glx_context) {
    *error = "XrGraphicsBindingOpenGLXlibKHR needs xDisplay, glxDrawable and glxContext";
    return nullptr;
  }
  auto b = std::make_unique<XlibBinding>();
  if (!b->init(x_display, glx_drawable, glx_context, error)) return nullptr;
  return b;
}

std::unique_ptr<GlBinding> GlBinding::egl(void* get_proc_address, void* egl_display, void* egl_context,
                                          std::string* error) {
  if (!get_proc_address || !egl_display || !egl_context) {
    *error = "XrGraphicsBindingEGLMNDX needs getProcAddress, display and context";
    return nullptr;
  }
  auto b = std::make_unique<EglBinding>();
  if (!b->init(get_proc_address, egl_display, egl_context, error)) return nullptr;
  return b;
}

SessionBinding binding_from_chain(const void* next, bool xlib_enabled, bool egl_enabled) {
  SessionBinding out;
  for (auto* n = static_cast<const XrBaseInStructure*>(next); n != nullptr; n = n->next) {
    if (n->type == XR_TYPE_GRAPHICS_BINDING_OPENGL_XLIB_KHR && xlib_enabled) {
      const auto& b = *reinterpret_cast<const XrGraphicsBindingOpenGLXlibKHR*>(n);
      out.binding = GlBinding::xlib(b.xDisplay, static_cast<uint64_t>(b.glxDrawable), b.glxContext, &out.message);
    } else if (n->type == XR_TYPE_GRAPHICS_BINDING_EGL_MNDX && egl_enabled) {
      const auto& b = *reinterpret_cast<const XrGraphicsBindingEGLMNDX*>(n);
      out.binding = GlBinding::egl(reinterpret_cast<void*>(b.getProcAddress), b.display, b.context, &out.message);
    } else {
      out.message = "xrCreateSession: a graphics binding of structure type " + std::to_string(n->type) +
                    " this headset does not take (it takes XrGraphicsBindingOpenGLXlibKHR with XR_KHR_opengl_enable, "
                    "XrGraphicsBindingEGLMNDX with XR_MNDX_egl_enable as well)";
      out.result = XR_ERROR_GRAPHICS_DEVICE_INVALID;
      return out;
    }
    if (!out.binding) {
      out.result = XR_ERROR_GRAPHICS_DEVICE_INVALID;
      return out;
    }
    if (n->next != nullptr) {
      out.binding.reset();
      out.message = "xrCreateSession: more than one graphics binding in the chain";
      out.result = XR_ERROR_VALIDATION_FAILURE;
      return out;
    }
  }
  return out;
}

bool write_png_rgb(const std::string& path, const std::vector<uint8_t>& rgba, int width, int height,
                   std::string* error) {
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) {
    *error = path + ": cannot write (" + std::strerror(errno) + ")";
    return false;
  }
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    std::fclose(f);
    *error = path + ": libpng failed while writing";
    return false;
  }
  png_init_io(png, f);
  png_set_IHDR(png, info, static_cast<png_uint_32>(width), static_cast<png_uint_32>(height), 8, PNG_COLOR_TYPE_RGB,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  png_set_filler(png, 0, PNG_FILLER_AFTER);  // rows are RGBA: libpng drops the 4th byte
  for (int r = 0; r < height; ++r) {
    png_write_row(png, const_cast<png_bytep>(rgba.data() + static_cast<size_t>(r) * width * 4));
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  const bool closed = std::fclose(f) == 0;
  if (!closed) *error = path + ": error closing the file";
  return closed;
}

}  // namespace spacevla::sim_headset
