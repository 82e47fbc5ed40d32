// Headless MuJoCo 2.2 rendering on CPU (Mesa llvmpipe) or any GPU that EGL exposes.
//
// Conventions (docs/DESIGN.md §4):
//  - Images are row-major with the TOP-LEFT pixel first. MuJoCo's mjr_readPixels is bottom-up; the
//    rows are flipped in exactly one function (flip_rows in renderer.cpp).
//  - Frame::rgb is cv::Mat3b holding R, G, B in channel order 0, 1, 2 (NOT OpenCV's BGR).
//  - Frame::depth_m is the depth along the camera's optical axis (z in the OpenCV optical frame), in
//    metres, recovered from the non-linear GL depth buffer d in [0, 1] of the glFrustum projection:
//      depth_m = znear / (1 - d * (1 - znear / zfar)),
//    with znear = model.vis.map.znear * model.stat.extent, zfar = model.vis.map.zfar * extent (the
//    exact clip planes the frame was rendered with). Pixels where nothing was drawn (d == 1) are +inf.
//  - Cameras are given in the OpenCV optical frame (x right, y down, z forward) plus a vertical field
//    of view (or full square-pixel pinhole intrinsics); the GL frustum is set from those intrinsics,
//    so any camera roll is kept. The MuJoCo camera convention is converted only by projection/camera.hpp
//    (T_world_mjcam_from_optical / T_world_cam_from_mujoco / intrinsics_from_mujoco_fovy). A rendered
//    point p lands at the pixel that Renderer::camera_model(...).project_world(p) gives.
//
// GL context: created headless, without any window system.
//  - egl:    Mesa's surfaceless platform (eglGetPlatformDisplayEXT(EGL_PLATFORM_SURFACELESS_MESA)),
//            desktop GL (eglBindAPI(EGL_OPENGL_API)), no pbuffer (eglMakeCurrent with EGL_NO_SURFACE).
//  - osmesa: Mesa's off-screen library (dropped by Mesa 25.1; prefer EGL).
//  - auto:   EGL, then OSMesa when EGL cannot make a context.
//  Both libraries are dlopen'ed at run time; neither is linked. The process settles on ONE backend with
//  the first Renderer: MuJoCo's GL loader takes eglGetProcAddress whenever libEGL is loaded, so an
//  OSMesa context is unusable in a process that has loaded libEGL (docs/DESIGN.md §8). Asking for OSMesa
//  after that throws with a message that says so (run it in a fresh process).
//  The environment variable SPACEVLA_GL (auto | egl | osmesa) overrides RendererOptions::gl_backend.
//
// Threads: a Renderer is used by one thread at a time; every call makes its context current on the
// calling thread.
#pragma once

#include <functional>
#include <memory>
#include <string>

#include <mujoco/mujoco.h>
#include <opencv2/core.hpp>

#include "spacevla/projection/camera.hpp"

namespace spacevla::sim_backend {

enum class GlBackend { kAuto, kEgl, kOsmesa };

// "auto" | "egl" | "osmesa" (case-insensitive). Throws std::invalid_argument naming `what` (e.g.
// "RendererOptions.gl_backend") and the accepted names otherwise.
GlBackend parse_gl_backend(const std::string& name, const std::string& what = "gl backend");
const char* to_string(GlBackend backend);

// True when libEGL is mapped into this process (then OSMesa cannot work here; see above).
bool libegl_is_loaded();

struct RendererOptions {
  int width = 224;   // pixels
  int height = 224;  // pixels
  std::string gl_backend = "auto";  // auto | egl | osmesa; SPACEVLA_GL overrides
  bool shadows = true;              // mjRND_SHADOW (see shadow_map_size for its cost)
  bool reflections = true;          // mjRND_REFLECTION (only matters for reflective planes)
  int multisamples = -1;            // offscreen MSAA samples; -1: the model's visual.quality.offsamples
  // Shadow map side in texels; -1: the model's visual.quality.shadowsize (MuJoCo's default 4096). The
  // shadow pass costs about the same at any image size, so at 224x224 this dominates the frame time.
  int shadow_map_size = -1;
  // Sites (grasp sites, the tcp, the object centre) are markers for code, not scenery: drawn, they
  // would hand a policy the answer (a green dot on the grasp point even in the no-anchor baseline).
  // On only for debugging views.
  bool show_sites = false;
};

// The camera to render from: a free camera in the OpenCV optical frame, or one of the model's cameras.
// A free camera is either (T_world_cam, fovy_deg), rendered with
// projection::intrinsics_from_mujoco_fovy(width, height, fovy_deg), or a full pinhole
// projection::Camera (from_camera) with square pixels (fx == fy) and any principal point, whose
// intrinsics must be of the renderer's size and whose distortion must be zero (GL cannot distort).
struct RenderCamera {
  int camera_id = -1;  // >= 0: the model's camera with this id (pose from mjData, fovy from the model)
  projection::Isometry3d T_world_cam = projection::Isometry3d::Identity();  // camera_id < 0: optical frame
  double fovy_deg = 45.0;            // camera_id < 0 and intrinsics.width == 0: vertical fov
  projection::Intrinsics intrinsics;  // camera_id < 0 and width > 0: exact pinhole (fovy_deg unused)

  static RenderCamera free_camera(const projection::Isometry3d& T_world_cam, double fovy_deg) {
    RenderCamera c;
    c.T_world_cam = T_world_cam;
    c.fovy_deg = fovy_deg;
    return c;
  }
  // Throws std::invalid_argument when `camera` has distortion (checked here) or, at render time, when
  // fx != fy or its size is not the renderer's.
  static RenderCamera from_camera(const projection::Camera& camera);
  static RenderCamera model_camera(int camera_id) {
    RenderCamera c;
    c.camera_id = camera_id;
    return c;
  }
};

struct RenderRequest {
  bool rgb = true;
  bool depth = false;         // Frame::depth_m (read from the RGB pass; forces that pass)
  bool segmentation = false;  // Frame::geom_id / body_id (a second, flat-shaded pass)
  // Called after the model's geoms are in the scene and before drawing: appends marker geoms
  // (mjv_initGeom / mjv_makeConnector into scene->geoms[scene->ngeom++], within scene->maxgeom) that
  // are drawn like the model's (the XR view's ray, hit point and anchors). They carry no model id:
  // segmentation reads them as background (-1).
  std::function<void(mjvScene*)> decorate;
};

// Outputs; each Mat is (re)allocated only when its size changes, so a reused Frame does not allocate.
struct Frame {
  cv::Mat3b rgb;      // RGB8, top-left origin
  cv::Mat1f depth_m;  // metres along the optical axis; +inf where nothing was drawn
  cv::Mat1i geom_id;  // model geom id of the visible surface; -1 for background / decor
  cv::Mat1i body_id;  // model body id of that geom (model->geom_bodyid); -1 likewise
};

class Renderer {
 public:
  // Sets model->vis.global.offwidth/offheight to at least the image size (and offsamples /
  // shadowsize when options.multisamples / shadow_map_size are given; these stay set on the model)
  // before making the MuJoCo GL context. The model must outlive the Renderer. Throws
  // std::invalid_argument for bad options (bad backend name, size out of range) and std::runtime_error
  // when no GL context can be made (the message names each backend tried and why). MuJoCo itself
  // reports GL failures inside mjr_makeContext through mju_error (which exits unless the process set
  // mju_user_error). A moved-from Renderer must not be used.
  Renderer(mjModel* model, const RendererOptions& options = {});
  Renderer(mjModel* model, int width, int height, const std::string& gl_backend = "auto");
  ~Renderer();
  Renderer(Renderer&&) noexcept;
  Renderer& operator=(Renderer&&) noexcept;
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Renders `data`'s current state (mj_forward or mj_step must have run) into `out`.
  void render(mjData* data, const RenderCamera& camera, Frame* out, const RenderRequest& what = {});
  Frame render(mjData* data, const RenderCamera& camera, const RenderRequest& what = {});

  // The pinhole model the render matches: the camera's optical-frame pose (for a model camera, from
  // data->cam_xpos / cam_xmat) and intrinsics_from_mujoco_fovy(width, height, fovy) (or the
  // from_camera intrinsics). Throws std::invalid_argument for a camera render() would refuse.
  projection::Camera camera_model(const mjData* data, const RenderCamera& camera) const;

  void set_shadows(bool on);
  bool shadows() const;
  int width() const;
  int height() const;
  GlBackend backend() const;       // kEgl or kOsmesa: the one in use
  std::string gl_renderer() const;  // GL_RENDERER / GL_VERSION, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)"

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace spacevla::sim_backend
