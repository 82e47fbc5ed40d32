// The tabletop scene of one episode: the UR3 + gripper (assets/robots/ur3_robot.xml), the table
// (assets/meshes/table.obj), ONE kitchen object (mug | pot | thermos | saucepan) on a free joint,
// a floor, lights and a fixed camera "front". Built as MJCF text and compiled by MuJoCo 2.2.2.
//
// World layout (docs/DESIGN.md section 4: metres, radians, z up, robot base at the world origin):
//   * Table frame (origin = centre of the table's TOP surface) at world (0.40, 0, 0), no rotation:
//     the table top is the plane z = kTableTopZ = 0, spanning x in [-0.20, 1.00], y in [-0.40, 0.40].
//     The UR3 stands ON the table (its base housing sits on the top), 0.20 m from the back edge
//     (x = -0.20) and centred across it; the floor (plane) is at z = -0.75 where the legs end.
//   * Objects stand on the table at an object-frame pose (x, y, yaw) in the WORLD frame: object frame
//     = world translation (x, y, kTableTopZ + drop_height), rotation Rz(yaw). Object frames follow
//     assets/objects.json: z up, origin at the centre of the bottom footprint, handle along +x.
//   * Reach: kReachRegion (x in [0.20, 0.40], y in [-0.20, 0.20]) is the recommended region for the
//     object frame's (x, y): from there the tcp reaches every grasp affordance of every object along
//     -approach, given a suitable yaw (UR3 reach ~0.5 m from the shoulder axis; the tcp is 0.16 m
//     beyond the wrist_3 joint). tabletop_mjcf() only requires that the object's rotated bounding
//     box lies on the table top; staying inside the region is the caller's business.
//     Checked with the DH kinematics (tabletop_test.cpp, ReachRegionReachesEveryAffordance, at the
//     region's corners, edge midpoints and centre): every TOP-DOWN affordance near the object axis
//     (mug/saucepan rim, thermos cap) is reachable at any object yaw; every affordance, including the
//     SIDE ones (mug handle, pot handles, thermos body) and the saucepan handle (which sticks out
//     0.26 m), is reachable when the yaw turns it to face 135 deg (or -135 deg) from the radial
//     direction (base -> object), i.e. diagonally back towards the robot: see
//     reachable_yaw(). Facing straight away from or straight at the robot often is NOT reachable
//     (the 0.16 m flange-to-tcp tool folds into the wrist near the base, or the wrist overshoots).
//   * Home: kUr3HomeQ (ur3_model.hpp) has the arm over -x, behind the table's back edge (tcp at
//     about (-0.30, -0.11, 0.23)). kTabletopReadyQ is the same pose panned by pi: the tool points
//     down over the reach region (tcp at about (0.30, 0.11, 0.23)). Neither touches the table.
//   * Camera "front": fixed, at world (0.0, -0.60, 0.80) (kFrontCameraPos), looking at (0.30, 0, 0.05)
//     (the middle of the reach region), fovy 45 deg; image right is world (0.89, -0.45, 0) (the robot
//     on the left). Mounted as a cell would mount one: on a post beside the robot's base at the
//     table's -y side, looking down 48 deg across the reach region. Side grasps face diagonally back
//     towards the robot (reachable_yaw below), so a camera across the table from the robot sees them
//     from behind their object (the former camera at (1.05, 0, 0.50): the mug handle directly
//     visible, at least half of its mark, in 52 % of the episodes' start frames, the pot handles in
//     31-36 %, the thermos body in 0 %), while this one sees them all (100 % of the handles, 58 % of
//     the thermos bodies whose robot-facing side turns away from it). Over the expert's pre-grasp
//     frames the descending gripper covers part of the approach (collect reports both figures per
//     affordance). It looks down its own -z with y up (MuJoCo's convention; the OpenCV conversion
//     lives in sim_backend/render, not here).
//
// Names in the compiled model:
//   body "object" with free joint "object_free"; visual mesh geom "object_visual" (group 1,
//   contype 0 conaffinity 0, massless); collision geoms "object_col_<part>_<i>" (primitives only,
//   group 3, default contype/conaffinity 1 so they touch the table and the robot); site
//   "object_center" on the body axis at half the bounding-box height; one site per grasp affordance,
//   "grasp_<affordance>" (e.g. "grasp_handle"), at the objects.json point with its z axis along the
//   approach vector. Body "table" (static) with the collision plane "table_top" (bounded by
//   the rules, not by the plane), collision boxes "table_leg_<i>" and visual geom "table_visual";
//   geom "floor"; camera "front".
//
// Collision decomposition (MuJoCo collides convex shapes only; the meshes are visual only):
//   * open vessels (mug, pot, saucepan): the wall is a ring of 16 boxes (wall thickness radially,
//     outer faces tangent to the outer radius so the ring is the circumscribed 16-gon, z from 0 to
//     the rim height), the floor 8 diametral boxes (a 16-gon with the inner radius) from 1 mm above
//     the bottom to the floor thickness. Every box starts a little above the bottom: the object stands
//     on 8 small sphere feet on a ring at its footprint's edge.
//   * loop handles (mug, pot): chains of capsules along the handle's centre line (legs + arc),
//     radius = the tube radius. Saucepan handle: one capsule along the straight tube.
//   * thermos: body and cap each 8 diametral boxes (16-gons of their radii).
//   Masses (kg): mug 0.3, pot 0.8, thermos 0.5, saucepan 0.7, spread over the collision geoms in
//   proportion to their volume. Friction: sliding 1.0, torsional 0.03, rolling 0.0001, condim 4
//   (MuJoCo uses the larger of the pair's coefficients). The torsional 0.03 m stands in for the
//   contact patch of a real soft pad: with the robot's 0.01 the saucepan, held 3/4 along its
//   handle, swings out of the grasp; with 0.03 all eight affordances hold a 10 cm lift
//   (tabletop_test.cpp, FrictionGrasp). Object-table contact at rest: one exact plane-sphere contact
//   per foot, 8 in all (MuJoCo 2.2's box-box collider launched boxes resting face to face on a box
//   table top; see docs/DESIGN.md §8).
//
// Loading: the MJCF text is handed to mj_loadXML through a MuJoCo VFS (mj_makeEmptyFileVFS, which
// exists in 2.2.2) under the virtual file name <assets>/scenes/tabletop_<object>.xml. MuJoCo 2.2.2
// resolves <include file="../robots/ur3_robot.xml"/> and the mesh files ("../meshes/<name>.obj")
// from that name's folder on disk, so assets/scenes/ must exist (it does: it holds a README). The
// same text written to a file in assets/scenes/ loads with mj_loadXML directly.
#pragma once

#include <Eigen/Geometry>
#include <mujoco/mujoco.h>

#include <array>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "spacevla/sim_backend/ur3_model.hpp"

namespace spacevla::sim_backend {

// --- World layout --------------------------------------------------------------------------------
inline constexpr double kTableTopZ = 0.0;                       // world z of the table top
inline constexpr std::array<double, 3> kTableFramePos = {0.40, 0.0, 0.0};  // table frame in world
inline constexpr std::array<double, 2> kTableHalfExtent = {0.6, 0.4};      // top half-size x, y
inline constexpr double kTableThickness = 0.04;
inline constexpr double kTableHeight = 0.75;                    // top to floor
inline constexpr double kFloorZ = kTableTopZ - kTableHeight;

struct PlanarRegion {
  double x_min, x_max, y_min, y_max;
  bool contains(double x, double y) const {
    return x >= x_min && x <= x_max && y >= y_min && y <= y_max;
  }
};
// Where objects should be placed so that every grasp affordance is reachable (world frame).
inline constexpr PlanarRegion kReachRegion = {0.20, 0.40, -0.20, 0.20};

// kUr3HomeQ panned by pi: the tool points straight down over the reach region.
inline constexpr JointVector kTabletopReadyQ = {kPi, -kPi / 2, kPi / 2, -kPi / 2, -kPi / 2, 0.0};

inline constexpr std::array<const char*, 4> kTabletopObjects = {"mug", "pot", "thermos", "saucepan"};

// Names in the compiled model.
inline constexpr const char* kObjectBody = "object";
inline constexpr const char* kObjectJoint = "object_free";
inline constexpr const char* kObjectVisualGeom = "object_visual";
inline constexpr const char* kObjectCenterSite = "object_center";
inline constexpr const char* kTableBody = "table";
inline constexpr const char* kTableTopGeom = "table_top";
inline constexpr const char* kFrontCamera = "front";
// Where camera "front" is and what it looks at (world frame, metres): see the layout notes above.
inline constexpr std::array<double, 3> kFrontCameraPos = {0.0, -0.60, 0.80};
inline constexpr std::array<double, 3> kFrontCameraTarget = {0.30, 0.0, 0.05};
// "grasp_<affordance>", e.g. grasp_site_name("handle") == "grasp_handle".
std::string grasp_site_name(const std::string& affordance);

// <SPACEVLA_ASSETS_DIR> baked in at build time.
std::string default_assets_dir();

struct TabletopSpec {
  std::string object = "mug";  // mug | pot | thermos | saucepan
  // Object frame in the world: translation (x, y, kTableTopZ + drop_height), rotation Rz(yaw).
  double x = 0.30;
  double y = 0.0;
  double yaw = 0.0;
  double drop_height = 0.0;  // >= 0; 0 = resting on the table top
  std::string assets_dir = default_assets_dir();
};

// T_world_object of the spec (the object's initial pose, qpos0 of its free joint).
Eigen::Isometry3d object_pose(const TabletopSpec& spec);

// Mass (kg) of each known object; throws std::invalid_argument for an unknown name.
double object_mass(const std::string& object);

// The MJCF text of the episode scene. Throws std::invalid_argument with a clear message for an
// unknown object name ("unknown tabletop object 'x' (known: mug, pot, thermos, saucepan)"), a
// non-finite pose, a negative drop height, or a footprint that leaves the table top; and
// std::runtime_error when objects.json cannot be read.
std::string tabletop_mjcf(const TabletopSpec& spec);

// Compiles tabletop_mjcf(spec) (see "Loading" above). Throws what tabletop_mjcf throws, and
// MjcfLoadError "cannot compile tabletop scene '<object>': <MuJoCo's error>" when MuJoCo fails.
MjModelPtr load_tabletop(const TabletopSpec& spec);

// Compiles MJCF text through a MuJoCo VFS under the virtual file name `virtual_path`, from whose
// folder MuJoCo 2.2.2 resolves relative includes and mesh files on disk (so that folder must exist).
// Throws MjcfLoadError "<error_prefix><MuJoCo's error>".
MjModelPtr load_mjcf_text(const std::string& xml, const std::string& virtual_path, const std::string& error_prefix);

// An object yaw that makes the affordance reachable from the robot with the object at world (x, y):
// the affordance's horizontal direction in the object frame (its approach vector's x-y part, or, for
// a mostly top-down affordance, |approach_xy| < 0.7, the direction from the object axis to its
// point) is turned to face atan2(y, x) + 3 pi / 4 (side = +1) or atan2(y, x) - 3 pi / 4
// (side = -1). Result in [-pi, pi].
// Throws std::invalid_argument when the object or affordance is unknown.
double reachable_yaw(const TabletopSpec& spec_with_object, const std::string& affordance, double x,
                     double y, int side = +1);

// Ids in a compiled tabletop model. find() throws std::runtime_error naming a missing element.
struct TabletopIndices {
  Ur3Indices robot;
  int object_body = -1;
  int object_joint = -1;
  int object_qpos = -1;  // 7 values: x y z qw qx qy qz
  int object_dof = -1;   // 6 values
  int object_visual_geom = -1;
  std::vector<int> object_collision_geoms;
  int object_center_site = -1;
  std::map<std::string, int> grasp_sites;  // affordance name -> site id
  int table_body = -1;
  std::vector<int> table_collision_geoms;
  int front_camera = -1;

  static TabletopIndices find(const mjModel* m);
};

// mj_resetData, then the arm at q (qpos and position-servo ctrl), the gripper open (ctrl 1, fingers
// at full width), the object at its compiled initial pose; then mj_forward.
void reset_to_home(const mjModel* m, mjData* d, const JointVector& q = kUr3HomeQ);

}  // namespace spacevla::sim_backend
