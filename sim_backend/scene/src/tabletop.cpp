// The tabletop scene: MJCF text for one episode and its compilation. See tabletop.hpp for the world
// layout, the names and the collision decomposition.
#include "spacevla/sim_backend/tabletop.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <sstream>
#include <iomanip>

#include "spacevla/projection/asset_catalog.hpp"

namespace spacevla::sim_backend {
namespace {

using Eigen::Vector3d;

// One collision primitive in the object frame.
struct Prim {
  std::string part;
  std::string type;     // box | capsule | sphere
  Vector3d pos = Vector3d::Zero();
  double yaw = 0.0;     // box: rotation about the object z axis
  Vector3d size = Vector3d::Zero();  // box: half-extents; capsule, sphere: (radius, -, -)
  Vector3d from = Vector3d::Zero(), to = Vector3d::Zero();  // capsule end points
  double volume() const {
    if (type == "box") return 8.0 * size.x() * size.y() * size.z();
    if (type == "sphere") return 4.0 / 3.0 * kPi * size.x() * size.x() * size.x();
    const double r = size.x(), len = (to - from).norm();
    return kPi * r * r * len + 4.0 / 3.0 * kPi * r * r * r;
  }
};

constexpr int kWallSegments = 16;  // ring of boxes (circumscribed 16-gon)

// What an object stands on: kFeet small spheres on a ring at its footprint's edge, their bottoms at
// z = 0; every box starts kFootClearance above. Plane-sphere contacts are exact and one per foot: 8
// contacts for a resting object instead of 4 per box corner (64 for a vessel's wall ring), which
// made the noslip pass the most expensive part of a control step. A box corner reaches the table
// only once the object tilts by more than ~1.5 degrees.
constexpr int kFeet = 8;
constexpr double kFootRadius = 0.003;
constexpr double kFootClearance = 0.001;

void add_feet(std::vector<Prim>& out, double ring_radius) {
  for (int k = 0; k < kFeet; ++k) {
    const double a = 2.0 * kPi * (k + 0.5) / kFeet;
    Prim p;
    p.part = "foot";
    p.type = "sphere";
    p.pos = Vector3d(ring_radius * std::cos(a), ring_radius * std::sin(a), kFootRadius);
    p.size = Vector3d(kFootRadius, 0, 0);
    out.push_back(p);
  }
}

// Open vessel: outer radius R, rim height H, wall thickness, floor thickness (generate_meshes.py).
void add_vessel(std::vector<Prim>& out, double R, double H, double wall, double bottom) {
  const double t = std::tan(kPi / kWallSegments);
  for (int k = 0; k < kWallSegments; ++k) {
    const double a = 2.0 * kPi * k / kWallSegments;
    Prim p;
    p.part = "wall";
    p.type = "box";
    const double rc = R - wall / 2.0;
    p.pos = Vector3d(rc * std::cos(a), rc * std::sin(a), (H + kFootClearance) / 2.0);
    p.yaw = a;
    p.size = Vector3d(wall / 2.0, R * t, (H - kFootClearance) / 2.0);
    out.push_back(p);
  }
  add_feet(out, R - wall / 2.0);
  // Floor: kWallSegments/2 diametral boxes = a 16-gon with apothem R - wall, lifted above the feet.
  const double lift = 2 * kFootClearance, r_in = R - wall;
  for (int k = 0; k < kWallSegments / 2; ++k) {
    Prim p;
    p.part = "floor";
    p.type = "box";
    p.pos = Vector3d(0, 0, (lift + bottom) / 2.0);
    p.yaw = 2.0 * kPi * k / kWallSegments;
    p.size = Vector3d(r_in, r_in * t, (bottom - lift) / 2.0);
    out.push_back(p);
  }
}

// Solid 16-gon prism of apothem r from z0 to z1 (kWallSegments/2 diametral boxes).
void add_solid_round(std::vector<Prim>& out, const std::string& part, double r, double z0, double z1) {
  const double t = std::tan(kPi / kWallSegments);
  for (int k = 0; k < kWallSegments / 2; ++k) {
    Prim p;
    p.part = part;
    p.type = "box";
    p.pos = Vector3d(0, 0, (z0 + z1) / 2.0);
    p.yaw = 2.0 * kPi * k / kWallSegments;
    p.size = Vector3d(r, r * t, (z1 - z0) / 2.0);
    out.push_back(p);
  }
}

// Capsule chain along a polyline (x-z plane, y = 0).
void add_capsule_chain(std::vector<Prim>& out, const std::string& part, const std::vector<Vector3d>& path,
                       double radius) {
  for (size_t i = 0; i + 1 < path.size(); ++i) {
    Prim p;
    p.part = part;
    p.type = "capsule";
    p.size = Vector3d(radius, 0, 0);
    p.from = path[i];
    p.to = path[i + 1];
    out.push_back(p);
  }
}

// The loop handle of generate_meshes.py (a sideways U in the x-z plane): upper leg from the wall
// out to x_turn, a half circle of radius (z_high - z_low)/2 over the outside, lower leg back. The
// legs start at x_start (chosen so the capsule's end cap stays inside the wall). sign = +1 for +x.
std::vector<Vector3d> loop_handle(double x_start, double z_low, double z_high, double x_apex,
                                  int arc_segments, double sign) {
  const double r = (z_high - z_low) / 2.0, zc = (z_high + z_low) / 2.0, x_turn = x_apex - r;
  const bool legs = x_start < x_turn - 1e-6;  // else the legs are inside the arc's end caps
  std::vector<Vector3d> path;
  if (legs) path.emplace_back(sign * x_start, 0, z_high);
  for (int i = 0; i <= arc_segments; ++i) {
    const double a = kPi / 2.0 - kPi * i / arc_segments;
    path.emplace_back(sign * (x_turn + r * std::cos(a)), 0, zc + r * std::sin(a));
  }
  if (legs) path.emplace_back(sign * x_start, 0, z_low);
  return path;
}

std::vector<Prim> collision_prims(const std::string& object) {
  std::vector<Prim> out;
  if (object == "mug") {
    const double R = 0.04, H = 0.095, wall = 0.004, bottom = 0.006, tube = 0.006, apex = 0.069;
    add_vessel(out, R, H, wall, bottom);
    add_capsule_chain(out, "handle", loop_handle(R - wall + tube, 0.025, 0.075, apex, 6, +1), tube);
  } else if (object == "pot") {
    const double R = 0.09, H = 0.11, wall = 0.004, bottom = 0.005, tube = 0.006, apex = 0.114;
    add_vessel(out, R, H, wall, bottom);
    add_capsule_chain(out, "handle_pos_x", loop_handle(R - wall + tube, 0.08, 0.10, apex, 4, +1), tube);
    add_capsule_chain(out, "handle_neg_x", loop_handle(R - wall + tube, 0.08, 0.10, apex, 4, -1), tube);
  } else if (object == "thermos") {
    add_solid_round(out, "body", 0.035, kFootClearance, 0.20);
    add_feet(out, 0.035 - kFootRadius);
    add_solid_round(out, "cap", 0.03, 0.20, 0.25);
  } else if (object == "saucepan") {
    const double R = 0.08, H = 0.07, wall = 0.004, bottom = 0.005, tube = 0.009;
    add_vessel(out, R, H, wall, bottom);
    // Straight tube from mid-wall (0.078, 0, 0.06) to the free end (0.26, 0, 0.085). The capsule
    // starts where its cap stays inside the wall and stops one radius short of the flat end.
    const Vector3d start(R - wall / 2.0, 0, 0.06), end(0.26, 0, 0.085);
    const Vector3d axis = (end - start).normalized();
    const Vector3d from = start + axis * ((R - wall + tube - start.x()) / axis.x());
    add_capsule_chain(out, "handle", {from, end - axis * tube}, tube);
  }
  return out;
}

void check_object_name(const std::string& object) {
  for (const char* n : kTabletopObjects)
    if (object == n) return;
  std::string known;
  for (const char* n : kTabletopObjects) known += (known.empty() ? "" : ", ") + std::string(n);
  throw std::invalid_argument("unknown tabletop object '" + object + "' (known: " + known + ")");
}

std::string fmt(double v) {
  if (std::abs(v) < 1e-15) v = 0.0;
  std::ostringstream s;
  s << std::setprecision(10) << v;
  return s.str();
}
std::string fmt3(const Vector3d& v) { return fmt(v.x()) + " " + fmt(v.y()) + " " + fmt(v.z()); }

// MuJoCo quaternion (w x y z) of Rz(yaw).
std::string quat_yaw(double yaw) {
  return fmt(std::cos(yaw / 2)) + " 0 0 " + fmt(std::sin(yaw / 2));
}

std::string xyaxes_looking_at(const Vector3d& pos, const Vector3d& target) {
  const Vector3d z = (pos - target).normalized();  // camera looks along -z
  const Vector3d x = Vector3d::UnitZ().cross(z).normalized();
  const Vector3d y = z.cross(x);
  return fmt3(x) + " " + fmt3(y);
}

}  // namespace

std::string grasp_site_name(const std::string& affordance) { return "grasp_" + affordance; }

std::string default_assets_dir() { return SPACEVLA_ASSETS_DIR; }

Eigen::Isometry3d object_pose(const TabletopSpec& spec) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Vector3d(spec.x, spec.y, kTableTopZ + spec.drop_height);
  T.linear() = Eigen::AngleAxisd(spec.yaw, Vector3d::UnitZ()).toRotationMatrix();
  return T;
}

double object_mass(const std::string& object) {
  check_object_name(object);
  if (object == "mug") return 0.3;
  if (object == "pot") return 0.8;
  if (object == "thermos") return 0.5;
  return 0.7;  // saucepan
}

std::string tabletop_mjcf(const TabletopSpec& spec) {
  check_object_name(spec.object);
  if (!std::isfinite(spec.x) || !std::isfinite(spec.y) || !std::isfinite(spec.yaw) ||
      !std::isfinite(spec.drop_height))
    throw std::invalid_argument("tabletop spec for '" + spec.object + "': pose is not finite");
  if (spec.drop_height < 0)
    throw std::invalid_argument("tabletop spec for '" + spec.object + "': negative drop_height " +
                                fmt(spec.drop_height));

  const projection::AssetCatalog catalog(spec.assets_dir);
  const projection::ObjectAsset& asset = catalog.object(spec.object);
  const Eigen::Isometry3d T_world_object = object_pose(spec);

  // The rotated footprint must stay on the table top.
  for (int i = 0; i < 4; ++i) {
    const Vector3d c((i & 1) ? asset.bbox_max.x() : asset.bbox_min.x(),
                     (i & 2) ? asset.bbox_max.y() : asset.bbox_min.y(), 0.0);
    const Vector3d w = T_world_object * c;
    if (std::abs(w.x() - kTableFramePos[0]) > kTableHalfExtent[0] ||
        std::abs(w.y() - kTableFramePos[1]) > kTableHalfExtent[1])
      throw std::invalid_argument("tabletop spec for '" + spec.object + "': footprint corner (" +
                                  fmt(w.x()) + ", " + fmt(w.y()) + ") is off the table top");
  }

  const std::vector<Prim> prims = collision_prims(spec.object);
  double total_volume = 0.0;
  for (const Prim& p : prims) total_volume += p.volume();
  const double density = object_mass(spec.object) / total_volume;

  const Vector3d cam_pos(kFrontCameraPos[0], kFrontCameraPos[1], kFrontCameraPos[2]);
  const Vector3d cam_target(kFrontCameraTarget[0], kFrontCameraTarget[1], kFrontCameraTarget[2]);
  const Vector3d table_pos(kTableFramePos[0], kTableFramePos[1], kTableTopZ);

  std::ostringstream x;
  x << "<!-- Generated by spacevla::sim_backend::tabletop_mjcf (sim_backend/scene). Object '" << spec.object
    << "' at world x=" << fmt(spec.x) << " y=" << fmt(spec.y) << " yaw=" << fmt(spec.yaw)
    << ". Paths resolve from assets/scenes/. -->\n";
  x << "<mujoco model=\"tabletop_" << spec.object << "\">\n";
  x << "  <compiler angle=\"radian\"/>\n";
  x << "  <option timestep=\"0.002\" integrator=\"implicit\" cone=\"elliptic\" impratio=\"10\" "
       "noslip_iterations=\"5\" gravity=\"0 0 -9.81\"/>\n";
  // MuJoCo 2.2 preallocates 100 contacts by default; a vessel resting on the table alone makes 64,
  // and dropped contacts let objects tip over untouched. Expert episodes peak at 96 contacts and 387
  // constraint rows (collect's metadata.json: max_contacts, max_constraint_rows): 4x margin. Not
  // more: mjData holds dense njmax x njmax matrices (efc_AR: 4000 rows were 128 MB per mjData, and
  // the controller and the expert's rehearsals each make one), zeroed at every mj_makeData.
  x << "  <size nconmax=\"400\" njmax=\"1600\"/>\n";
  x << "  <visual><headlight ambient=\"0.3 0.3 0.3\" diffuse=\"0.4 0.4 0.4\" specular=\"0.1 0.1 0.1\"/>"
       "<quality shadowsize=\"2048\"/></visual>\n";
  x << "  <include file=\"../robots/ur3_robot.xml\"/>\n";
  x << "  <asset>\n";
  x << "    <texture name=\"floor_tex\" type=\"2d\" builtin=\"checker\" rgb1=\"0.35 0.35 0.38\" "
       "rgb2=\"0.28 0.28 0.3\" width=\"256\" height=\"256\"/>\n";
  x << "    <material name=\"floor_mat\" texture=\"floor_tex\" texrepeat=\"6 6\"/>\n";
  x << "    <mesh name=\"table_mesh\" file=\"../meshes/table.obj\"/>\n";
  x << "    <mesh name=\"" << spec.object << "_mesh\" file=\"../meshes/" << spec.object << ".obj\"/>\n";
  x << "  </asset>\n";
  x << "  <worldbody>\n";
  x << "    <light name=\"key\" directional=\"true\" pos=\"0.4 -0.6 2.0\" dir=\"0 0.3 -1\" "
       "diffuse=\"0.6 0.6 0.6\" castshadow=\"false\"/>\n";
  x << "    <light name=\"fill\" pos=\"1.2 0.6 1.5\" dir=\"-0.6 -0.3 -1\" diffuse=\"0.3 0.3 0.3\" "
       "castshadow=\"false\"/>\n";
  x << "    <geom name=\"floor\" type=\"plane\" pos=\"0 0 " << fmt(kFloorZ) << "\" size=\"3 3 0.05\" "
       "material=\"floor_mat\" friction=\"1 0.005 0.0001\"/>\n";
  x << "    <camera name=\"" << kFrontCamera << "\" mode=\"fixed\" pos=\"" << fmt3(cam_pos) << "\" xyaxes=\""
    << xyaxes_looking_at(cam_pos, cam_target) << "\" fovy=\"45\"/>\n";
  // Table: static body at the table frame (top surface centre).
  x << "    <body name=\"" << kTableBody << "\" pos=\"" << fmt3(table_pos) << "\">\n";
  x << "      <geom name=\"table_visual\" type=\"mesh\" mesh=\"table_mesh\" contype=\"0\" conaffinity=\"0\" "
       "group=\"1\" density=\"0\" rgba=\"0.55 0.4 0.28 1\"/>\n";
  // The top's collision surface is a PLANE, not a box: MuJoCo 2.2's box-box collider launches boxes
  // resting face to face on a box (the objects' decompositions are boxes): 13 of 32 untouched objects
  // jumped off the table within 8 s (tests/sim_backend/sim/resting_test.cpp); plane-box contacts are
  // exact. The plane is unbounded, so leaving the top's footprint counts as dropped (TaskRules).
  x << "      <geom name=\"" << kTableTopGeom << "\" type=\"plane\" size=\"" << fmt(kTableHalfExtent[0]) << " "
    << fmt(kTableHalfExtent[1]) << " 0.05\" group=\"3\" friction=\"1 0.005 0.0001\" rgba=\"0.55 0.4 0.28 1\"/>\n";
  {
    const double leg = 0.025, inset = 0.05 + leg, h = (kTableHeight - kTableThickness) / 2;
    int i = 0;
    for (double sx : {1.0, -1.0})
      for (double sy : {1.0, -1.0})
        x << "      <geom name=\"table_leg_" << i++ << "\" type=\"box\" size=\"" << fmt(leg) << " " << fmt(leg)
          << " " << fmt(h) << "\" pos=\"" << fmt(sx * (kTableHalfExtent[0] - inset)) << " "
          << fmt(sy * (kTableHalfExtent[1] - inset)) << " " << fmt(-kTableThickness - h)
          << "\" group=\"3\" rgba=\"0.55 0.4 0.28 1\"/>\n";
  }
  x << "    </body>\n";
  // The object.
  x << "    <body name=\"" << kObjectBody << "\" pos=\"" << fmt3(T_world_object.translation()) << "\" quat=\""
    << quat_yaw(spec.yaw) << "\">\n";
  x << "      <freejoint name=\"" << kObjectJoint << "\"/>\n";
  x << "      <geom name=\"" << kObjectVisualGeom << "\" type=\"mesh\" mesh=\"" << spec.object
    << "_mesh\" contype=\"0\" conaffinity=\"0\" group=\"1\" density=\"0\" rgba=\"0.85 0.85 0.8 1\"/>\n";
  std::map<std::string, int> count;
  for (const Prim& p : prims) {
    const std::string name = "object_col_" + p.part + "_" + std::to_string(count[p.part]++);
    x << "      <geom name=\"" << name << "\" type=\"" << p.type << "\" ";
    if (p.type == "box")
      x << "size=\"" << fmt3(p.size) << "\" pos=\"" << fmt3(p.pos) << "\" quat=\"" << quat_yaw(p.yaw) << "\" ";
    else if (p.type == "sphere")
      x << "size=\"" << fmt(p.size.x()) << "\" pos=\"" << fmt3(p.pos) << "\" ";
    else
      x << "size=\"" << fmt(p.size.x()) << "\" fromto=\"" << fmt3(p.from) << " " << fmt3(p.to) << "\" ";
    x << "mass=\"" << fmt(density * p.volume()) << "\" group=\"3\" condim=\"4\" "
         "friction=\"1 0.03 0.0001\" rgba=\"0.3 0.6 0.9 0.5\"/>\n";
  }
  const double h = asset.bbox_max.z() - asset.bbox_min.z();
  x << "      <site name=\"" << kObjectCenterSite << "\" pos=\"0 0 " << fmt(asset.bbox_min.z() + h / 2)
    << "\" size=\"0.005\" rgba=\"1 1 0 1\"/>\n";
  for (const projection::GraspAffordance& g : asset.grasps)
    x << "      <site name=\"" << grasp_site_name(g.name) << "\" pos=\"" << fmt3(g.p_object) << "\" zaxis=\""
      << fmt3(g.approach_object) << "\" size=\"0.005\" rgba=\"0 1 0 1\"/>\n";
  x << "    </body>\n";
  x << "  </worldbody>\n";
  // The robot's base housing stands on the table top: both are static, keep MuJoCo from pairing them.
  x << "  <contact><exclude body1=\"base_link\" body2=\"" << kTableBody << "\"/></contact>\n";
  x << "</mujoco>\n";
  return x.str();
}

MjModelPtr load_tabletop(const TabletopSpec& spec) {
  return load_mjcf_text(tabletop_mjcf(spec), spec.assets_dir + "/scenes/tabletop_" + spec.object + ".xml",
                        "cannot compile tabletop scene '" + spec.object + "': ");
}

MjModelPtr load_mjcf_text(const std::string& xml, const std::string& vname, const std::string& prefix) {
  struct VfsDeleter {
    void operator()(mjVFS* v) const {
      mj_deleteVFS(v);
      delete v;
    }
  };
  std::unique_ptr<mjVFS, VfsDeleter> vfs(new mjVFS);
  mj_defaultVFS(vfs.get());
  if (mj_makeEmptyFileVFS(vfs.get(), vname.c_str(), static_cast<int>(xml.size())) != 0)
    throw MjcfLoadError(prefix + "cannot create the virtual file");
  const int idx = mj_findFileVFS(vfs.get(), vname.c_str());
  if (idx < 0) throw MjcfLoadError(prefix + "virtual file not found after creation");
  std::memcpy(vfs->filedata[idx], xml.data(), xml.size());
  char error[1024] = {0};
  mjModel* m = mj_loadXML(vname.c_str(), vfs.get(), error, sizeof(error));
  if (!m) throw MjcfLoadError(prefix + (error[0] ? error : "unknown MuJoCo error"));
  return MjModelPtr(m);
}

TabletopIndices TabletopIndices::find(const mjModel* m) {
  TabletopIndices t;
  t.robot = Ur3Indices::find(m);
  auto need = [&](int type, const char* name) {
    const int id = mj_name2id(m, type, name);
    if (id < 0) throw std::runtime_error(std::string("tabletop model has no '") + name + "'");
    return id;
  };
  t.object_body = need(mjOBJ_BODY, kObjectBody);
  t.object_joint = need(mjOBJ_JOINT, kObjectJoint);
  t.object_qpos = m->jnt_qposadr[t.object_joint];
  t.object_dof = m->jnt_dofadr[t.object_joint];
  t.object_visual_geom = need(mjOBJ_GEOM, kObjectVisualGeom);
  t.object_center_site = need(mjOBJ_SITE, kObjectCenterSite);
  t.table_body = need(mjOBJ_BODY, kTableBody);
  t.front_camera = need(mjOBJ_CAMERA, kFrontCamera);
  for (int g = 0; g < m->ngeom; ++g) {
    const bool collides = m->geom_contype[g] != 0 || m->geom_conaffinity[g] != 0;
    if (!collides) continue;
    if (m->geom_bodyid[g] == t.object_body) t.object_collision_geoms.push_back(g);
    if (m->geom_bodyid[g] == t.table_body) t.table_collision_geoms.push_back(g);
  }
  for (int s = 0; s < m->nsite; ++s) {
    const char* n = mj_id2name(m, mjOBJ_SITE, s);
    if (n && m->site_bodyid[s] == t.object_body && std::strncmp(n, "grasp_", 6) == 0)
      t.grasp_sites[n + 6] = s;
  }
  return t;
}

double reachable_yaw(const TabletopSpec& spec_with_object, const std::string& affordance, double x,
                     double y, int side) {
  check_object_name(spec_with_object.object);
  const projection::AssetCatalog catalog(spec_with_object.assets_dir);
  const projection::ObjectAsset& asset = catalog.object(spec_with_object.object);
  const projection::GraspAffordance* g = nullptr;
  for (const auto& a : asset.grasps)
    if (a.name == affordance) g = &a;
  if (!g)
    throw std::invalid_argument("object '" + spec_with_object.object + "' has no grasp affordance '" +
                                affordance + "'");
  Eigen::Vector2d dir = g->approach_object.head<2>();
  if (dir.norm() < 0.7) dir = g->p_object.head<2>();  // mostly top-down: where the point sits
  const double local = dir.norm() > 1e-9 ? std::atan2(dir.y(), dir.x()) : 0.0;
  const double target = std::atan2(y, x) + (side >= 0 ? 1.0 : -1.0) * 3.0 * kPi / 4.0;
  return std::remainder(target - local, 2.0 * kPi);
}

void reset_to_home(const mjModel* m, mjData* d, const JointVector& q) {
  const Ur3Indices idx = Ur3Indices::find(m);
  mj_resetData(m, d);
  for (int i = 0; i < 6; ++i) {
    d->qpos[idx.arm_qpos[i]] = q[i];
    d->ctrl[idx.arm_actuator[i]] = q[i];
  }
  for (int i = 0; i < 2; ++i) d->qpos[idx.finger_qpos[i]] = kGripperMaxWidth / 2;
  d->ctrl[idx.gripper_actuator] = 1.0;
  mj_forward(m, d);
}

}  // namespace spacevla::sim_backend
