#include "spacevla/sim_backend/renderer.hpp"

#include <cmath>
#include <cstdlib>
#include <limits>
#include <stdexcept>
#include <utility>
#include <vector>

#include "gl_context.hpp"

namespace spacevla::sim_backend {

namespace {

using projection::Isometry3d;
using projection::Vector3d;

constexpr int kMaxSide = 8192;

// THE row flip: MuJoCo's buffers are bottom-up (OpenGL's lower-left origin); every output is
// top-left origin. `convert` maps one source element to one output element.
template <class Src, class Dst, class Convert>
void flip_rows(const Src* bottom_up, int width, int height, cv::Mat_<Dst>* top_down, Convert convert) {
  top_down->create(height, width);
  for (int v = 0; v < height; ++v) {
    const Src* src = bottom_up + static_cast<size_t>(height - 1 - v) * width;
    Dst* dst = top_down->template ptr<Dst>(v);
    for (int u = 0; u < width; ++u) dst[u] = convert(src[u]);
  }
}

}  // namespace

struct Renderer::Impl {
  mjModel* model = nullptr;
  int width = 0, height = 0;
  bool shadows = true, reflections = true;
  std::unique_ptr<detail::GlContext> gl;
  mjvScene scene;
  mjvOption option;
  mjvCamera view;
  mjrContext con;
  bool have_scene = false, have_con = false;
  std::vector<unsigned char> rgb_bottom_up;
  std::vector<float> depth_bottom_up;
  std::vector<int> geom_of_segcolour;  // index: segid + 1 (0: background) -> geom id or -1
  float znear = 0, zfar = 0;           // clip planes of the last render, metres

  ~Impl() {
    if (gl) {
      try {
        gl->make_current();
      } catch (...) {
      }
    }
    if (have_con) mjr_freeContext(&con);
    if (have_scene) mjv_freeScene(&scene);
    gl.reset();
  }

  // Pose (optical frame) and pinhole intrinsics of `camera`, validated.
  void resolve(const mjData* data, const RenderCamera& camera, Isometry3d* T_world_cam,
               projection::Intrinsics* K) const {
    if (camera.camera_id >= 0) {
      if (camera.camera_id >= model->ncam) {
        throw std::invalid_argument("RenderCamera.camera_id: " + std::to_string(camera.camera_id) +
                                    " is not a camera of the model (ncam = " + std::to_string(model->ncam) + ")");
      }
      const mjtNum* p = data->cam_xpos + 3 * camera.camera_id;
      const mjtNum* R = data->cam_xmat + 9 * camera.camera_id;  // row-major
      Isometry3d T_world_mjcam = Isometry3d::Identity();
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) T_world_mjcam.linear()(r, c) = R[3 * r + c];
      }
      T_world_mjcam.translation() = Vector3d(p[0], p[1], p[2]);
      *T_world_cam = projection::T_world_cam_from_mujoco(T_world_mjcam);
      *K = projection::intrinsics_from_mujoco_fovy(width, height, model->cam_fovy[camera.camera_id]);
      return;
    }
    if (!camera.T_world_cam.matrix().allFinite()) {
      throw std::invalid_argument("RenderCamera.T_world_cam: pose is not finite");
    }
    *T_world_cam = camera.T_world_cam;
    if (camera.intrinsics.width == 0) {
      if (!(camera.fovy_deg > 0.0 && camera.fovy_deg < 180.0)) {
        throw std::invalid_argument("RenderCamera.fovy_deg: " + std::to_string(camera.fovy_deg) +
                                    " must be in (0, 180) degrees");
      }
      *K = projection::intrinsics_from_mujoco_fovy(width, height, camera.fovy_deg);
      return;
    }
    const projection::Intrinsics& k = camera.intrinsics;
    if (k.width != width || k.height != height) {
      throw std::invalid_argument("RenderCamera.intrinsics: size " + std::to_string(k.width) + "x" +
                                  std::to_string(k.height) + " is not the renderer's " + std::to_string(width) +
                                  "x" + std::to_string(height));
    }
    projection::Camera probe;
    probe.intrinsics = k;
    if (std::string why = projection::check_camera(probe, "RenderCamera"); !why.empty()) {
      throw std::invalid_argument(why);
    }
    if (std::abs(k.fx - k.fy) > 1e-9 * std::max(k.fx, k.fy)) {
      throw std::invalid_argument("RenderCamera.intrinsics: fx " + std::to_string(k.fx) + " != fy " +
                                  std::to_string(k.fy) + "; MuJoCo renders square pixels only");
    }
    *K = k;
  }

  // Scene update + GL camera. mjvCamera cannot roll, so the scene's GL cameras are overwritten with the
  // exact pose; the free mjvCamera only approximates it for MuJoCo's transparency sort.
  //
  // The frustum reproduces the pinhole K exactly. With glFrustum(l, r, b, t, n, f), a point at
  // normalised optical coordinates (x, y) = (X/Z, Y/Z) lands at continuous window coordinates
  // W (n x - l) / (r - l) from the left and H (t + n y) / (t - b) from the top; OpenCV pixel centres
  // sit at those minus 0.5. Hence t - b = H n / f, r - l = W n / f (mjr_render sets r - l from the
  // viewport's aspect ratio: square pixels), t = (cy + 0.5) n / f, centre (l + r) / 2 =
  // (W / 2 - cx - 0.5) n / f. intrinsics_from_mujoco_fovy gives centre 0 and t = n tan(fovy / 2).
  void update_scene(mjData* data, const Isometry3d& T_world_cam, const projection::Intrinsics& K) {
    const Isometry3d T_world_mjcam = projection::T_world_mjcam_from_optical(T_world_cam);
    const Vector3d pos = T_world_mjcam.translation();
    const Vector3d forward = -T_world_mjcam.linear().col(2);  // MuJoCo cameras look down their -z
    const Vector3d up = T_world_mjcam.linear().col(1);
    view.type = mjCAMERA_FREE;
    view.distance = 1.0;
    for (int i = 0; i < 3; ++i) view.lookat[i] = pos[i] + forward[i];
    view.azimuth = std::atan2(forward.y(), forward.x()) * 180.0 / M_PI;
    view.elevation = std::asin(std::max(-1.0, std::min(1.0, forward.z()))) * 180.0 / M_PI;
    mjv_updateScene(model, data, &option, nullptr, &view, mjCAT_ALL, &scene);

    znear = static_cast<float>(model->vis.map.znear * model->stat.extent);
    zfar = static_cast<float>(model->vis.map.zfar * model->stat.extent);
    const double n_over_f = znear / K.fy;
    const float top = static_cast<float>((K.cy + 0.5) * n_over_f);
    const float bottom = static_cast<float>((K.cy + 0.5 - K.height) * n_over_f);
    const float centre = static_cast<float>((0.5 * K.width - K.cx - 0.5) * n_over_f);
    for (mjvGLCamera& c : scene.camera) {
      for (int i = 0; i < 3; ++i) {
        c.pos[i] = static_cast<float>(pos[i]);
        c.forward[i] = static_cast<float>(forward[i]);
        c.up[i] = static_cast<float>(up[i]);
      }
      c.frustum_center = centre;
      c.frustum_bottom = bottom;
      c.frustum_top = top;
      c.frustum_near = znear;
      c.frustum_far = zfar;
    }
    scene.stereo = mjSTEREO_NONE;
    scene.enabletransform = 0;
    scene.flags[mjRND_SHADOW] = shadows ? 1 : 0;
    scene.flags[mjRND_REFLECTION] = reflections ? 1 : 0;
  }
};

Renderer::Renderer(mjModel* model, int width, int height, const std::string& gl_backend)
    : Renderer(model, [&] {
        RendererOptions o;
        o.width = width;
        o.height = height;
        o.gl_backend = gl_backend;
        return o;
      }()) {}

Renderer::Renderer(mjModel* model, const RendererOptions& options) : impl_(std::make_unique<Impl>()) {
  if (!model) throw std::invalid_argument("Renderer: model is null");
  if (options.width < 1 || options.width > kMaxSide || options.height < 1 || options.height > kMaxSide) {
    throw std::invalid_argument("RendererOptions: size " + std::to_string(options.width) + "x" +
                                std::to_string(options.height) + " must be within [1, " +
                                std::to_string(kMaxSide) + "] on each side");
  }
  if (options.shadow_map_size != -1 && (options.shadow_map_size < 16 || options.shadow_map_size > 16384)) {
    throw std::invalid_argument("RendererOptions.shadow_map_size: " + std::to_string(options.shadow_map_size) +
                                " must be -1 (the model's) or in [16, 16384]");
  }
  if (options.multisamples < -1 || options.multisamples > 64) {
    throw std::invalid_argument("RendererOptions.multisamples: " + std::to_string(options.multisamples) +
                                " must be -1 (the model's) or in [0, 64]");
  }
  GlBackend backend = parse_gl_backend(options.gl_backend, "RendererOptions.gl_backend");
  if (const char* env = std::getenv("SPACEVLA_GL"); env && *env) backend = parse_gl_backend(env, "SPACEVLA_GL");

  Impl& s = *impl_;
  s.model = model;
  s.width = options.width;
  s.height = options.height;
  s.shadows = options.shadows;
  s.reflections = options.reflections;
  s.gl = detail::make_gl_context(backend, s.width, s.height);  // current on return

  model->vis.global.offwidth = std::max(model->vis.global.offwidth, s.width);
  model->vis.global.offheight = std::max(model->vis.global.offheight, s.height);
  if (options.multisamples >= 0) model->vis.quality.offsamples = options.multisamples;
  if (options.shadow_map_size > 0) model->vis.quality.shadowsize = options.shadow_map_size;

  mjv_defaultOption(&s.option);
  if (!options.show_sites) {
    for (int g = 0; g < mjNGROUP; ++g) s.option.sitegroup[g] = 0;
  }
  mjv_defaultCamera(&s.view);
  mjv_defaultScene(&s.scene);
  mjv_makeScene(model, &s.scene, std::max(1000, 2 * model->ngeom + 200));
  s.have_scene = true;
  mjr_defaultContext(&s.con);
  mjr_makeContext(model, &s.con, mjFONTSCALE_100);
  s.have_con = true;
  if (!s.con.offFBO || s.con.offWidth < s.width || s.con.offHeight < s.height) {
    throw std::runtime_error("Renderer: MuJoCo made no " + std::to_string(s.width) + "x" +
                             std::to_string(s.height) + " offscreen buffer (got " +
                             std::to_string(s.con.offWidth) + "x" + std::to_string(s.con.offHeight) + ")");
  }
  mjr_setBuffer(mjFB_OFFSCREEN, &s.con);
  if (s.con.currentBuffer != mjFB_OFFSCREEN) throw std::runtime_error("Renderer: mjr_setBuffer(mjFB_OFFSCREEN) failed");

  const size_t n = static_cast<size_t>(s.width) * s.height;
  s.rgb_bottom_up.resize(3 * n);
  s.depth_bottom_up.resize(n);
  s.geom_of_segcolour.reserve(static_cast<size_t>(s.scene.maxgeom) + 1);
  s.gl->release();  // every later call binds it on its own thread (detail::CurrentContext)
}

Renderer::~Renderer() = default;
Renderer::Renderer(Renderer&&) noexcept = default;
Renderer& Renderer::operator=(Renderer&&) noexcept = default;

void Renderer::render(mjData* data, const RenderCamera& camera, Frame* out, const RenderRequest& what) {
  if (!data || !out) throw std::invalid_argument("Renderer::render: data and out must not be null");
  Impl& s = *impl_;
  Isometry3d T_world_cam;
  projection::Intrinsics K;
  s.resolve(data, camera, &T_world_cam, &K);

  const detail::CurrentContext current(*s.gl);
  mjr_setBuffer(mjFB_OFFSCREEN, &s.con);
  s.update_scene(data, T_world_cam, K);
  if (what.decorate) what.decorate(&s.scene);
  const mjrRect viewport{0, 0, s.width, s.height};

  if (what.rgb || what.depth) {
    s.scene.flags[mjRND_SEGMENT] = 0;
    s.scene.flags[mjRND_IDCOLOR] = 0;
    mjr_render(viewport, &s.scene, &s.con);
    mjr_readPixels(what.rgb ? s.rgb_bottom_up.data() : nullptr, what.depth ? s.depth_bottom_up.data() : nullptr,
                   viewport, &s.con);
    if (what.rgb) {
      flip_rows(reinterpret_cast<const cv::Vec3b*>(s.rgb_bottom_up.data()), s.width, s.height, &out->rgb,
                [](const cv::Vec3b& c) { return c; });
    }
    if (what.depth) {
      const double n = s.znear, ratio = 1.0 - static_cast<double>(s.znear) / s.zfar;
      flip_rows(s.depth_bottom_up.data(), s.width, s.height, &out->depth_m, [n, ratio](float d) {
        return d >= 1.0f ? std::numeric_limits<float>::infinity() : static_cast<float>(n / (1.0 - d * ratio));
      });
    }
  }

  if (what.segmentation) {
    // mjRND_IDCOLOR paints scene geom i flat with colour i + 1 = r + 256 g + 65536 b (0: background).
    s.geom_of_segcolour.assign(static_cast<size_t>(s.scene.ngeom) + 1, -1);
    for (int i = 0; i < s.scene.ngeom; ++i) {
      const mjvGeom& g = s.scene.geoms[i];
      if (g.segid >= 0 && g.segid < s.scene.ngeom && g.objtype == mjOBJ_GEOM) {
        s.geom_of_segcolour[static_cast<size_t>(g.segid) + 1] = g.objid;
      }
    }
    s.scene.flags[mjRND_SEGMENT] = 1;
    s.scene.flags[mjRND_IDCOLOR] = 1;
    mjr_render(viewport, &s.scene, &s.con);
    mjr_readPixels(s.rgb_bottom_up.data(), nullptr, viewport, &s.con);
    s.scene.flags[mjRND_SEGMENT] = 0;
    s.scene.flags[mjRND_IDCOLOR] = 0;
    const std::vector<int>& table = s.geom_of_segcolour;
    flip_rows(reinterpret_cast<const cv::Vec3b*>(s.rgb_bottom_up.data()), s.width, s.height, &out->geom_id,
              [&table](const cv::Vec3b& c) {
                const size_t colour = c[0] | (c[1] << 8) | (c[2] << 16);
                return colour < table.size() ? table[colour] : -1;
              });
    out->body_id.create(s.height, s.width);
    const int* geom_bodyid = s.model->geom_bodyid;
    for (int v = 0; v < s.height; ++v) {
      const int* g = out->geom_id.ptr<int>(v);
      int* b = out->body_id.ptr<int>(v);
      for (int u = 0; u < s.width; ++u) b[u] = g[u] >= 0 ? geom_bodyid[g[u]] : -1;
    }
  }
}

Frame Renderer::render(mjData* data, const RenderCamera& camera, const RenderRequest& what) {
  Frame f;
  render(data, camera, &f, what);
  return f;
}

projection::Camera Renderer::camera_model(const mjData* data, const RenderCamera& camera) const {
  projection::Camera cam;
  impl_->resolve(data, camera, &cam.T_world_cam, &cam.intrinsics);
  return cam;
}

RenderCamera RenderCamera::from_camera(const projection::Camera& camera) {
  if (!camera.distortion.is_zero()) {
    throw std::invalid_argument("RenderCamera::from_camera: camera.distortion must be zero (GL renders an ideal "
                                "pinhole; undistort or render larger and remap)");
  }
  RenderCamera c;
  c.T_world_cam = camera.T_world_cam;
  c.intrinsics = camera.intrinsics;
  return c;
}

void Renderer::set_shadows(bool on) { impl_->shadows = on; }
bool Renderer::shadows() const { return impl_->shadows; }
int Renderer::width() const { return impl_->width; }
int Renderer::height() const { return impl_->height; }
GlBackend Renderer::backend() const { return impl_->gl->backend(); }

std::string Renderer::gl_renderer() const {
  using GetString = const unsigned char* (*)(unsigned);
  const detail::CurrentContext current(*impl_->gl);
  auto get_string = reinterpret_cast<GetString>(impl_->gl->proc_address("glGetString"));
  if (!get_string) return "?";
  const unsigned char* renderer = get_string(0x1F01);  // GL_RENDERER
  const unsigned char* version = get_string(0x1F02);   // GL_VERSION
  return std::string(renderer ? reinterpret_cast<const char*>(renderer) : "?") + " / GL " +
         (version ? reinterpret_cast<const char*>(version) : "?");
}

}  // namespace spacevla::sim_backend
