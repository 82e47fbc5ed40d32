#include "spacevla/sim_backend/simulator.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "spacevla/projection/asset_catalog.hpp"
#include "spacevla/sim_backend/task_input.hpp"

namespace spacevla::sim_backend {

namespace pj = spacevla::projection;

namespace {

// The reach region's centre, 5 cm above the table: what the moving cameras look at.
const Eigen::Vector3d kLookAt(0.5 * (kReachRegion.x_min + kReachRegion.x_max),
                              0.5 * (kReachRegion.y_min + kReachRegion.y_max), kTableTopZ + 0.05);
// Where place spots are drawn (world frame, on the table, reachable), and how far from the object.
constexpr PlanarRegion kPlaceRegion = {0.22, 0.38, -0.20, 0.20};
constexpr double kMinPlaceDistance_m = 0.15;
// Affordance points closer than this to the object axis are reachable at any object yaw.
constexpr double kAnyYawRadius_m = 0.10;
// Hand-held jitter: an AR(1) random walk per axis (offset <- decay * offset + noise).
constexpr double kJitterDecay = 0.8;
constexpr double kJitterStep_m = 0.002;
constexpr double kJitterStep_rad = 0.003;

// Empty when the path is usable for a scripted camera; otherwise what is wrong with which point.
std::string check_camera_path(const std::vector<CameraPathPoint>& path) {
  if (path.empty()) return "camera_path: scripted camera motion needs at least one point";
  if (path.size() > kMaxCameraPathPoints) {
    return "camera_path: " + std::to_string(path.size()) + " points is over the limit of " +
           std::to_string(kMaxCameraPathPoints);
  }
  for (size_t i = 0; i < path.size(); ++i) {
    const std::string field = "camera_path[" + std::to_string(i) + "]";
    if (!path[i].eye_world.allFinite() || !path[i].target_world.allFinite()) return field + ": not finite";
    if ((path[i].target_world - path[i].eye_world).norm() < 1e-3) {
      return field + ": eye_world and target_world are less than 1 mm apart (no viewing direction)";
    }
  }
  return {};
}

}  // namespace

const JointVector& tabletop_start_q(const std::string& assets_dir) {
  static const JointVector q = [&assets_dir] {
    Ur3Model ur3(assets_dir + "/robots/ur3.xml");
    ur3.set_arm_qpos(kTabletopReadyQ);
    ur3.set_arm_ctrl(kTabletopReadyQ);
    ur3.set_gripper_ctrl(1.0);
    ur3.forward();
    CartesianController controller(ur3);
    for (int i = 0; i < 3; ++i) controller.step(Action{0, 0, 0.04, 0, 0, 0, 1});
    return controller.q_cmd();
  }();
  return q;
}

CameraMotion parse_camera_motion(const std::string& name) {
  if (name == "static") return CameraMotion::kStatic;
  if (name == "orbit") return CameraMotion::kOrbit;
  if (name == "jitter") return CameraMotion::kJitter;
  if (name == "scripted") return CameraMotion::kScripted;
  throw std::invalid_argument("camera motion '" + name + "' is not static, orbit, jitter or scripted");
}

Simulator::Simulator(SimOptions options) : options_(std::move(options)) {}
Simulator::~Simulator() = default;

EpisodeInfo plan_episode(const EpisodeConfig& config, const SimOptions& options) {
  std::mt19937_64 rng(config.seed);
  auto uniform = [&rng](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); };

  EpisodeInfo episode;
  episode.seed = config.seed;
  episode.object = config.object.empty()
                       ? kTabletopObjects[std::uniform_int_distribution<size_t>(0, kTabletopObjects.size() - 1)(rng)]
                       : config.object;
  if (std::find(kTabletopObjects.begin(), kTabletopObjects.end(), episode.object) == kTabletopObjects.end()) {
    throw std::invalid_argument("object: '" + episode.object + "' is not mug, pot, thermos or saucepan");
  }
  const pj::AssetCatalog catalog(options.assets_dir);
  const pj::ObjectAsset& asset = catalog.object(episode.object);
  if (config.affordance.empty()) {
    episode.affordance = asset.grasps[std::uniform_int_distribution<size_t>(0, asset.grasps.size() - 1)(rng)].name;
  } else {
    episode.affordance = config.affordance;
  }
  const pj::GraspAffordance* grasp = nullptr;
  for (const pj::GraspAffordance& g : asset.grasps) {
    if (g.name == episode.affordance) grasp = &g;
  }
  if (grasp == nullptr) {
    std::string known;
    for (const pj::GraspAffordance& g : asset.grasps) known += (known.empty() ? "" : ", ") + g.name;
    throw std::invalid_argument("affordance: '" + episode.affordance + "' is not one of " + episode.object + "'s (" +
                                known + ")");
  }
  TabletopSpec& spec = episode.spec;
  spec.assets_dir = options.assets_dir;
  spec.object = episode.object;
  spec.x = uniform(kReachRegion.x_min + 0.02, kReachRegion.x_max - 0.02);
  spec.y = uniform(kReachRegion.y_min + 0.02, kReachRegion.y_max - 0.02);
  // Side grasps, and points far off the axis (the saucepan's long handle), reach only from some
  // yaws (tabletop.hpp); rims and the cap from any.
  const bool needs_yaw = grasp->approach_object.head<2>().norm() >= 0.7 ||
                         grasp->p_object.head<2>().norm() > kAnyYawRadius_m;
  const int side = rng() % 2 ? +1 : -1;
  // A yaw can swing the saucepan's handle off the table near the region's edge: draw again (the
  // yaw; or, when the affordance dictates the yaw, the position).
  for (int attempt = 0;; ++attempt) {
    spec.yaw = needs_yaw ? reachable_yaw(spec, episode.affordance, spec.x, spec.y, side) : uniform(-M_PI, M_PI);
    try {
      tabletop_mjcf(spec);
      break;
    } catch (const std::invalid_argument&) {
      if (attempt >= 100) throw;
      if (needs_yaw) {
        spec.x = uniform(kReachRegion.x_min + 0.02, kReachRegion.x_max - 0.02);
        spec.y = uniform(kReachRegion.y_min + 0.02, kReachRegion.y_max - 0.02);
      }
    }
  }
  Eigen::Vector2d place(uniform(kPlaceRegion.x_min, kPlaceRegion.x_max), uniform(kPlaceRegion.y_min, kPlaceRegion.y_max));
  for (int tries = 0; tries < 1000 && (place - Eigen::Vector2d(spec.x, spec.y)).norm() < kMinPlaceDistance_m; ++tries) {
    place = Eigen::Vector2d(uniform(kPlaceRegion.x_min, kPlaceRegion.x_max), uniform(kPlaceRegion.y_min, kPlaceRegion.y_max));
  }
  episode.anchors.p_object_grasp = grasp->p_object;
  episode.anchors.grasp_radius_m = options.grasp_radius_m;
  episode.anchors.p_world_place = Eigen::Vector3d(place.x(), place.y(), kTableTopZ);
  episode.anchors.place_radius_m = options.place_radius_m;
  return episode;
}

const SimObservation& Simulator::reset(const EpisodeConfig& config) {
  if (config.width < 16 || config.width > 4096 || config.height < 16 || config.height > 4096) {
    throw std::invalid_argument("image size " + std::to_string(config.width) + "x" + std::to_string(config.height) +
                                " is outside [16, 4096]");
  }
  // What the episode is about: object, affordance, poses — all from the seed unless given.
  EpisodeInfo episode = plan_episode(config, options_);
  const TabletopSpec& spec = episode.spec;
  if (config.camera_motion == CameraMotion::kScripted) {
    if (std::string err = check_camera_path(config.camera_path); !err.empty()) throw std::invalid_argument(err);
  } else if (!config.camera_path.empty()) {
    throw std::invalid_argument("camera_path: given, but the camera motion is not scripted");
  }

  // Build the new episode aside; the members change only once everything has worked.
  MjModelPtr model = load_tabletop(spec);
  MjDataPtr data(mj_makeData(model.get()));
  if (!data) throw std::runtime_error("mj_makeData failed");
  const TabletopIndices indices = TabletopIndices::find(model.get());
  reset_to_home(model.get(), data.get(), tabletop_start_q(options_.assets_dir));
  auto controller = std::make_unique<CartesianController>(model.get(), data.get());
  controller->reset();
  RendererOptions render_options;
  render_options.width = config.width;
  render_options.height = config.height;
  render_options.gl_backend = options_.gl_backend;
  render_options.shadows = options_.shadows;
  render_options.multisamples = options_.multisamples;
  renderer_.reset();  // one GL context at a time
  auto renderer = std::make_unique<Renderer>(model.get(), render_options);
  {
    const Eigen::Isometry3d T_world_object = object_pose(spec);
    episode.T_object_grasp = T_world_object.inverse() * site_pose(data.get(), indices.grasp_sites.at(episode.affordance));
    rest_z_m_ = T_world_object.translation().z();
  }

  config_ = config;
  episode_ = std::move(episode);
  camera_path_ = config.camera_path;
  controller_ = std::move(controller);
  renderer_ = std::move(renderer);
  indices_ = indices;
  data_ = std::move(data);
  model_ = std::move(model);
  camera_rng_.seed(config.seed ^ 0x9E3779B97F4A7C15ull);
  TaskRules rules = options_.rules;
  rules.table_x_min_m = kTableFramePos[0] - kTableHalfExtent[0];
  rules.table_x_max_m = kTableFramePos[0] + kTableHalfExtent[0];
  rules.table_y_min_m = kTableFramePos[1] - kTableHalfExtent[1];
  rules.table_y_max_m = kTableFramePos[1] + kTableHalfExtent[1];
  monitor_.reset(episode_.anchors, rest_z_m_, rules);
  observation_ = SimObservation{};
  last_step_ = StepResult{};
  observe();
  return observation_;
}

const SimObservation& Simulator::step(const double* action, size_t n) {
  if (!data_) throw std::logic_error("Simulator::step before the first reset");
  last_step_ = controller_->step(action, n);  // validates first: a bad action changes nothing
  ++observation_.step_index;
  observe();
  return observation_;
}

projection::Isometry3d Simulator::camera_pose(int step_index) {
  const double t = step_index * controller_->substeps() * model_->opt.timestep;
  switch (config_.camera_motion) {
    case CameraMotion::kOrbit: {
      const double theta_front = std::atan2(kFrontCameraPos[1] - kLookAt.y(), kFrontCameraPos[0] - kLookAt.x());
      // First towards the robot's back (decreasing azimuth), then past the front camera to the far side.
      const double theta = theta_front - options_.orbit_half_arc_rad * std::sin(2.0 * M_PI * t / options_.orbit_period_s);
      const Eigen::Vector3d eye = kLookAt + Eigen::Vector3d(options_.orbit_radius_m * std::cos(theta),
                                                            options_.orbit_radius_m * std::sin(theta),
                                                            options_.orbit_height_m);
      return pj::look_at(eye, kLookAt);
    }
    case CameraMotion::kScripted: {
      const CameraPathPoint& p = camera_path_[std::min(static_cast<size_t>(step_index), camera_path_.size() - 1)];
      return pj::look_at(p.eye_world, p.target_world);
    }
    default:
      return pj::Isometry3d::Identity();  // static and jitter start from the model's front camera
  }
}

void Simulator::observe() {
  const mjModel* m = model_.get();
  mjData* d = data_.get();
  SimObservation& obs = observation_;
  obs.time_s = d->time;

  const TaskStepInput in = task_step_input(m, d, indices_);
  obs.events = monitor_.update(in);
  obs.T_world_object = in.T_world_object;

  // Robot state.
  for (int j = 0; j < 6; ++j) obs.joint_positions_rad[j] = d->qpos[indices_.robot.arm_qpos[j]];
  obs.T_world_tcp = site_pose(d, indices_.robot.tcp_site);
  obs.gripper_opening = gripper_opening(d, indices_.robot);

  // The frame and the camera it was taken with.
  RenderCamera camera = RenderCamera::model_camera(indices_.front_camera);
  if (config_.camera_motion == CameraMotion::kOrbit || config_.camera_motion == CameraMotion::kScripted) {
    camera = RenderCamera::free_camera(camera_pose(obs.step_index), options_.fovy_deg);
  } else if (config_.camera_motion == CameraMotion::kJitter) {
    Eigen::Matrix<double, 6, 1>& offset = jitter_offset_;
    if (obs.step_index == 0) offset.setZero();
    std::normal_distribution<double> noise(0.0, 1.0);
    for (int k = 0; k < 6; ++k) offset[k] = kJitterDecay * offset[k] + (k < 3 ? kJitterStep_m : kJitterStep_rad) * noise(camera_rng_);
    const pj::Camera front = renderer_->camera_model(d, camera);
    pj::Isometry3d T = front.T_world_cam;
    T.translation() += offset.head<3>();
    T.linear() = (Eigen::AngleAxisd(offset[3], Eigen::Vector3d::UnitX()) *
                  Eigen::AngleAxisd(offset[4], Eigen::Vector3d::UnitY()) *
                  Eigen::AngleAxisd(offset[5], Eigen::Vector3d::UnitZ())).toRotationMatrix() * T.linear();
    camera = RenderCamera::free_camera(T, m->cam_fovy[indices_.front_camera]);
  }
  RenderRequest what;
  what.depth = config_.want_depth;
  what.segmentation = config_.want_segmentation;
  renderer_->render(d, camera, &obs.frame, what);
  obs.camera = renderer_->camera_model(d, camera);
}

}  // namespace spacevla::sim_backend
