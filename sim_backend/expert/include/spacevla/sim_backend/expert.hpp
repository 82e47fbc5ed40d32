// The privileged scripted expert: a phase state machine that reads the TRUE object and tcp poses from
// mjData and returns, once per control step, the next 7-DoF incremental action of the Cartesian
// controller (cartesian_controller.hpp): [dx dy dz droll dpitch dyaw gripper], world-frame
// translation (m), extrinsic world roll-pitch-yaw deltas (rad) about the tcp, gripper 0 closed /
// 1 open. It is the demonstrator for data collection and the reference for event-level action errors.
//
// Frames (docs/DESIGN.md section 4): metres, radians, world z up. The grasp target is the grasp site's
// pose in the OBJECT frame (T_object_grasp: origin = the grasp point on the surface, z = the
// approach vector, pointing away from the object towards where the gripper comes from). The place
// target is a world point on the table where the OBJECT CENTRE (site "object_center") should end.
//
// Tool orientation at the grasp: tool z = -approach (the gripper moves along -approach into the
// part); tool y (the pads' closing direction, ur3_robot.xml) = the grasp's closing axis, with the
// sign closest to the current tool y (so the wrist turns the short way). expert_grasp_for() picks
// the closing axis and depth per affordance:
//   * top-down rims ("rim": approach mostly +z, point off the axis): pads close RADIALLY, across the
//     wall; tcp kRimDepth below the rim top.
//   * top-down handle (saucepan "handle"): pads close across the tube (object z x radial).
//   * top-down point on the axis (thermos "cap"): free closing axis (the one nearest the current
//     tool y, so the wrist does not turn).
//   * side affordances (mug "handle", pot "handle_pos_x"/"handle_neg_x", thermos "body"): tool
//     horizontal, pads close along object z x approach (across the vertical handle tube or the
//     body); the handles' tool pitched ExpertConfig::side_pitch_rad below horizontal (the approach
//     turned up about the closing axis).
//
// Phases (phase_name()):
//   rise        tcp up to the transit height (object top + clearance_m, side grasps
//               side_clearance_m) if it starts lower;
//   transit     at the transit height to above the pre-grasp point, turning to the grasp orientation
//               (side grasps: the tool tilted to horizontal, handles to side_pitch_rad below, pointing
//               side_tilt_rad counter-clockwise from the radial direction base -> tcp, which keeps
//               the UR3's wrist above the tool instead of folding it under, into the table; of
//               the closing axis's two signs the one whose tilt pose is nearest the tool, so
//               from the same start every side grasp tilts the same way and only the turn
//               depends on the handle);
//   turn        side grasps only: the tool turned about the world z axis to the grasp orientation;
//   pregrasp    down to the pre-grasp pose: top-down grasps pregrasp_m out along the approach; side
//               grasps pregrasp_side_m out along the approach AND as much up (straight out along an
//               approach that faces the robot would fold the arm near its base);
//   approach    to the grasp pose (tcp depth_m beyond the grasp point along -approach), slowing to
//               slow_step_m per step within slow_zone_m;
//   close       gripper 0, pose held, for close_steps steps;
//   lift        straight up by lift_m;
//   carry       horizontally until the object's footprint centre (the centre's object-frame x-y at the
//               object's bottom; measured each step, so the grasp's lever arm, any slip and the tilt
//               of an object hanging from its grip are accounted for; for an object knocked onto its
//               side, tilt >= 45 deg, its centre) is over the place point.
//               Side grasps and long levers (saucepan handle) also turn the tool about world z by
//               the base-frame angle between the object centre and the place point, i.e. the grasp
//               configuration is carried as a joint-1 turn would carry it, so the arm keeps the
//               posture that reached the grasp. Top-down
//               grasps turn the tool (about its vertical axis) by a multiple of 45 deg more if that
//               keeps the carried object clear of the robot's base and shoulder. It hovers
//               there until the object has been held >= min_lifted_m up for min_lifted_steps steps
//               (a short carry must not put it down before the grasp counts), at most that many
//               extra steps;
//   lower       down until the object touches the table (contact in mjData) or its bottom reaches
//               place_clearance_m above the table top, slowing near it (the footprint centre kept over the point);
//   release     gripper 1, pose held, for open_steps steps;
//   retreat     back out along the approach (tool -z): top-down by retreat_m; side grasps the way they
//               came (pregrasp_side_m out and up);
//   retreat_up  up by retreat_up_m;
//   done        zero motion, gripper open.
// Every step the grasp pose is recomputed from the object's measured pose until the gripper closes.
//
// Side-grasp rehearsal (rehearse_side_grasps): at the first act() of a side grasp the expert copies
// mjData, and for tilt directions 90, 45, 135, 0, -45, -90, 180 deg runs its own phase machine with a
// default-config CartesianController on the copy until the carry starts; it keeps the first tilt whose
// rehearsal lifts the object >= 5 cm with no robot-table contact and no re-anchored target (else the
// best-scoring one). The episode's mjData is never written. Cost: up to ~0.5 s of CPU per candidate.
//
// Command tracking: the expert integrates its own actions into T_world_tcpCmd (a copy of what the
// controller composes), starting from the measured tcp at the first act(); it plans from that
// commanded pose, not the lagging measured one. If the measured tcp strays from it by more than
// resync_m / resync_rad (e.g. the controller re-anchored an unreachable target), it re-syncs to the
// measured pose (before any contact, phases rise .. pregrasp, already beyond resync_free_m /
// resync_free_rad, since the servos track within ~2 mm there). So call act() exactly once per control
// step and execute what it returns.
//
// Planning from the measured state (ExpertConfig::plan_from_measured, off by default): for DAgger
// (the learned policy drives, the expert only LABELS the states it visits), DART (the expert's action
// plus noise is executed) and hand-over (the expert takes over from whatever state another actor left).
// A mode of the same phase machine rather than a second expert, so that both share the grasp
// geometry, the carry planning and the side-grasp rehearsal; off by default because the default
// mode's actions (the recorded datasets, collect's byte-identical resume, the 98.5 % success figure)
// must not change: act() then runs the code path above unchanged. With it on, every act():
//   * plans from the MEASURED tcp (mjData), never from its own past commands (T_world_tcpCmd() is the
//     measured pose the step was planned from);
//   * completes a phase when the measured state is at its goal (within measured_reached_m /
//     measured_reached_rad, measured_grasp_m / measured_grasp_rad at the grasp), not when its own
//     action would get there: an action may not be executed. Several phases may complete in one
//     act(); the action is the first unfinished phase's step, so no step is a pause;
//   * holds poses (close, release, the carry height) by steering towards the latched goal, since
//     noise or another actor moves the tcp while it "holds";
//   * turns about world z (top-down transit, turn, carry) step towards the goal turned back about z
//     to one max_rot_rad step from here: from a slightly tilted measured pose, the geodesic to a goal
//     nearly 180 deg away has an axis far from vertical, and following it tilts the tool;
//   * re-derives the phase from the state where the state contradicts it:
//       - before close the gripper is commanded open; near the grasp (approach, or pregrasp within
//         open_wait_m of the grasp pose) it waits in place until the measured opening is >=
//         open_enough, and approaches only then;
//       - approach, tcp farther than off_path_m (or off_path_rad) from the pregrasp -> grasp segment
//         (pushed off): back to pregrasp, which backs out along that segment;
//       - pregrasp, tcp farther than pregrasp_off_path_m from both the descent to the pre-grasp and
//         the approach segment; transit / turn, tcp more than below_transit_m below the transit
//         height: back to rise (straight up, then transit), never diagonally through the object;
//       - before close, the object off the table (attached_lift_m up) and touching the robot (wedged
//         on a finger, or picked up by whoever drove before): lower it at the place point, release;
//       - close: once close_steps have passed, lift if both pads touch the object, or, after
//         max_close_steps, if one pad holds it off the table; else (the object not in the pads)
//         open and go back to pregrasp;
//       - lift / carry / lower: the object is lost when no pad has touched it for lost_steps steps or
//         the grasp point is farther than lost_m from the tcp (dropped, knocked out, forced open):
//         then open and re-plan the grasp from rise (side grasps rehearse again; recoveries() counts);
//       - lower: within place_align_m of the table it descends only with the footprint centre over
//         the place point (place_align_tol_m), else it moves it there first; touching down more
//         than place_retry_m off the point, it lifts a little and tries again instead of releasing;
//       - release: retreat only once neither pad touches the object (or open_steps + 10 passed);
//       - after the release: retreat as in the default mode, whatever the object does; done, with
//         the object upright on the table but its footprint centre farther than misplaced_m from
//         the place point (released elsewhere, pushed away): grasp it again from rise.
//   It reads only mjData (tcp, pad geoms and contacts, object pose) and its own phase: no action,
//   target or history of whoever drove the robot. The controller, when set, is only used as in the
//   default mode, to preview that a step executes exactly (its state is the robot's joint command).
//   Rehearsals of side grasps run in the same mode; a tilt direction must also pass a rehearsal with
//   seeded noise on its executed actions (rehearsal_noise_m / _rad), since noise can push the arm
//   through its elbow or wrist singularity during the tilt and turn.
//
// Limits: each translation component <= max_step_m (0.04 m, under the controller's 0.05 clamp per
// component), each RPY component <= max_rot_rad (0.15 rad, under its 0.25); per_component_limits
// false: the translation norm and the rotation angle instead.
// Deterministic: no randomness, the result depends only on the mjData sequence.
// Not thread-safe; one expert per episode (or reset() between episodes).
#pragma once

#include <Eigen/Geometry>
#include <mujoco/mujoco.h>

#include <array>
#include <string>

#include "spacevla/sim_backend/cartesian_controller.hpp"
#include "spacevla/sim_backend/tabletop.hpp"

namespace spacevla::sim_backend {

struct ExpertGrasp {
  // The grasp site in the object frame: origin on the surface, z = approach (outward).
  Eigen::Isometry3d T_object_grasp = Eigen::Isometry3d::Identity();
  // Object-frame direction the pads close along (perpendicular to the approach); zero = free
  // (any direction perpendicular to the approach; the expert keeps the current tool y).
  Eigen::Vector3d closing_axis_object = Eigen::Vector3d::Zero();
  // tcp (pads' centre) this far beyond the grasp point along -approach when closing.
  double depth_m = 0.02;
  // A side handle (a vertical tube): the approach may come in pitched (ExpertConfig::side_pitch_rad).
  // Not the thermos body: its grasp sits high on a tall object, where a pitched tool puts the wrist
  // out of reach at transit height (every attempt failed, stuck in rise / transit).
  bool pitch_side_approach = false;
};

// The grasp of an affordance of the loaded object (site "grasp_<affordance>"), with the closing axis
// and depth chosen as in the header comment. Throws std::invalid_argument for an unknown affordance.
ExpertGrasp expert_grasp_for(const mjModel* m, const TabletopIndices& idx, const std::string& affordance);

struct ExpertConfig {
  double max_step_m = 0.04;        // translation per step (each component; the norm without per_component_limits)
  double max_rot_rad = 0.15;       // rotation per step (yaw; the angle without per_component_limits)
  // Roll and pitch per step (with per_component_limits). Tilting the tool (side grasps: down to
  // horizontal) happens in few episodes; at 0.15 rad those steps were under 1 % of a dataset's and
  // lay beyond its q01 / q99. Slower, they repeat the limit often enough to become it.
  double max_tilt_rad = 0.06;
  // Limits per component, like the controller's clamps: a step goes along the straight line (and the
  // rotation axis) to its goal until its largest component reaches the limit, which it then equals
  // exactly. Long moves and large turns thus repeat the limit value, which becomes the training
  // split's q01 / q99 instead of a tail beyond them that OpenVLA's BOUNDS_Q99 normalisation clips.
  bool per_component_limits = true;
  double slow_step_m = 0.01;       // near contact (grasp approach, placing)
  double slow_zone_m = 0.03;       // distance to the goal below which slow_step_m applies
  double clearance_m = 0.07;       // safe tcp height above the object's top during transit
  double long_lever_m = 0.08;      // grasp-to-centre lever above which the carry turns the grasp
  double side_clearance_m = 0.065;  // the same for side grasps (tool tilting: an open pad swings ~4.5 cm below the tcp)
  double pregrasp_m = 0.08;        // pre-grasp distance along the approach (top-down grasps)
  double pregrasp_side_m = 0.04;   // side grasps: this far out along the approach and as far up
  double lift_m = 0.10;
  double place_clearance_m = 0.005;  // target object bottom height above the table when lowering
  double retreat_m = 0.08;
  double retreat_up_m = 0.06;
  double side_tilt_rad = kPi / 2;  // side grasps: tilt the tool towards radial + this, then turn
  // Side handles (ExpertGrasp::pitch_side_approach): the tool comes in pitched this far below
  // horizontal (the site's horizontal approach turned up about the closing axis; the pads still
  // close across the vertical tube). Horizontal, a side grasp whose tool points clockwise of the
  // radial direction out from the base (handle facing that way, the object near the base) puts the
  // wrist near the UR3's shoulder axis: in DART collects (seeds 7000.. and 7100.., side grasps
  // only) 6 of 93 such attempts succeeded against 50 of 78 for the other side grasps, and the
  // closed-loop policy grasped 4 of 17 of them. Pitched 40 deg the wrist sits higher and farther
  // out: 38 of 71 (assets/policies/README.md "Side handles pitched 40°"). Less than 0.775 rad
  // (44.4 deg), where the tool would stop counting as a side grasp (|tool z . world z| 0.7). The
  // phases test that on the object's current pose, so at 40 deg an object tilted more than ~4 deg
  // about the closing axis (one hanging from its handle) reads as a top-down grasp in that step;
  // the figures above include whatever that does.
  double side_pitch_rad = 40 * kPi / 180;
  // Side grasps: at the first act(), rehearse the grasp on a copy of mjData with a default
  // CartesianController for several tilt directions and keep the first that works.
  bool rehearse_side_grasps = true;
  int rehearsal_steps = 160;
  int close_steps = 5;
  int open_steps = 3;
  int settle_steps = 1;            // steps held at the grasp pose before closing
  // With a controller (ScriptedExpert::set_controller): a step is shrunk until the controller's
  // preview executes it unclamped, at full joint speed, not re-anchored, and with the commanded tcp
  // motion (FK of the joint command, before -> after) equal to the action within these.
  double ik_converged_m = 2e-4;
  double ik_converged_rad = 2e-3;
  int max_shrinks = 8;             // halvings at most (1/256 of the step)
  double reached_m = 1e-4;         // command-space goal tolerance
  double reached_rad = 1e-3;
  double resync_m = 0.03;
  double resync_rad = 0.3;
  // Phases before any contact (rise .. pregrasp): the tighter re-sync (see act()).
  double resync_free_m = 0.01;
  double resync_free_rad = 0.08;
  // Carry: lower only after the object has been held this high above its rest height for this many
  // consecutive steps (the grasp must be held up for a while to count).
  double min_lifted_m = 0.06;
  int min_lifted_steps = 8;
  // Top-down grasps: the carried object keeps this far (horizontally) from the robot's base axis
  // (base, shoulder and its motor housing reach ~0.115 m) if a turn about the tool axis allows it,
  // with the tcp at the place pose between these radii from the base axis.
  double base_keepout_m = 0.14;
  double carry_tcp_min_r_m = 0.15;
  double carry_tcp_max_r_m = 0.42;

  // Planning from the measured state (see the header comment). The tolerances are those of measured
  // poses (the servos track within ~2 mm; DART noise adds a few mm per step).
  bool plan_from_measured = false;
  double measured_reached_m = 0.005;
  double measured_reached_rad = 0.06;
  double measured_grasp_m = 0.004;     // the approach's goal
  double measured_grasp_rad = 0.05;
  double open_enough = 0.9;            // measured opening before approaching the grasp
  double open_wait_m = 0.06;           // pregrasp: wait for the gripper to open within this of the grasp pose
  double off_path_m = 0.015;           // approach -> pregrasp
  double off_path_rad = 0.3;
  double pregrasp_off_path_m = 0.03;   // pregrasp -> rise
  double below_transit_m = 0.03;       // transit / turn -> rise
  double lost_m = 0.06;                // lift .. lower: grasp point this far from the tcp
  int lost_steps = 2;                  // lift .. lower: steps in a row without pad contact
  int max_close_steps = 15;
  double attached_lift_m = 0.02;       // before close: object this high off the table, on the gripper
  double place_align_m = 0.02;         // lower: below this height above the table, over the point first
  // lower, below place_align_m: "over the point" is the footprint centre within this. Under DART noise the
  // default makes a tall object hanging from its top (the thermos by its cap) shuffle sideways with no
  // descent for ~8 of its last ~11 steps, where mug, saucepan and pot take 1-2 (docs/DESIGN.md §3);
  // collect --place-tolerance sets it. At most place_retry_m, or a touch-down could retry forever.
  double place_align_tol_m = 0.005;
  double place_retry_m = 0.01;         // lower: touched down this far off the point -> up and again
  double misplaced_m = 0.025;
  // Side-grasp rehearsals also with this noise on the executed actions (per component, seeded).
  double rehearsal_noise_m = 0.003;
  double rehearsal_noise_rad = 0.02;          // done: footprint centre this far from the place point -> again
  // The funnel (plan_from_measured only; off by default, so collect's DART data stays as it is). For
  // DAgger's labeller, whose states are a learned policy's: what to do next must follow from the
  // state, not from the way the phase machine got there. Without it, a tcp that came down next to the
  // grasp (the policy's diagonal descent) is labelled "straight up to the transit height", against
  // every demonstration; with it:
  //   * in the cone around the approach segment (pre-grasp -> grasp pose), of half-width off_path_m
  //     at the grasp growing by funnel_slope per metre of approach still to go, and the tool within
  //     off_path_rad of the grasp orientation: approach, straight to the grasp pose (a straight line
  //     from inside the cone to its apex stays inside); the cone goes on funnel_deep_m beyond the
  //     grasp pose (a policy that overshot the depth: back up to it);
  //   * top-down grasps, at or above the pre-grasp's height (which must clear the object's top by
  //     funnel_clear_m): straight to the pre-grasp, no rise and transit;
  //   * whether to close is a fact about the state, not the demonstrations' 4 mm: with the gripper
  //     open within funnel_try_m of the grasp pose, funnel_close_lateral_m of its approach line (the
  //     task counts a grasp only where the gripper's centre line enters the surface within the
  //     grasp anchor's 2 cm) and funnel_grasp_rad of its orientation, the expert rehearses on a
  //     copy of mjData (a controller of its own; close in place, then lift 6 steps) and labels
  //     "close, here" if the object comes up in both pads, tilted by at most funnel_tilt_rad. Else
  //     the approach closes at the grasp pose as before, within funnel_grasp_rad (the policies
  //     under-turn the wrist). Why: a policy hovering 1-2 cm off (its perception's floor) that is
  //     always told "a little closer" learns never to close. Measured: one DAgger round taught
  //     tinyvla not to close with either rule (docs/DESIGN.md §3), so this is not yet enough;
  //   * close, while the gripper has not closed yet (the policy did not close): judged again each
  //     step as above (close here, or approach); its clock starts when the gripper closes;
  //   * lift and carry follow the object too: the lift goes straight up from where the tcp is (not
  //     back to above the grasp), and once the object has been held up long enough to count
  //     (min_lifted_m for min_lifted_steps) the lift is over and, with the footprint centre over the
  //     place point (place_align_tol_m), the lowering starts at whatever height and tool turn the
  //     object was carried. Without it, a policy that lifts on its way to the place point and
  //     lowers the object there is labelled "lift" (back to above the grasp) until the time limit
  //     (rollout traces of the thermos cap, docs/DESIGN.md section 3).
  // Everything else (below the pre-grasp outside the cone: back up first) as without it.
  bool funnel = false;
  double funnel_slope = 0.5;
  double funnel_clear_m = 0.02;
  double funnel_deep_m = 0.02;
  double funnel_grasp_rad = 0.15;
  double funnel_try_m = 0.015;
  double funnel_tilt_rad = 0.25;
  double funnel_close_lateral_m = 0.01;
};

enum class ExpertPhase { kRise, kTransit, kTurn, kPregrasp, kApproach, kClose, kLift, kCarry, kLower, kRelease,
                         kRetreat, kRetreatUp, kDone };
const char* expert_phase_name(ExpertPhase phase);

class ScriptedExpert {
 public:
  // Non-owning: m must outlive the expert. p_world_place: where the object centre should end (its
  // z is ignored: the object is put down on the table).
  ScriptedExpert(const mjModel* m, const TabletopIndices& idx, const ExpertGrasp& grasp,
                 const Eigen::Vector3d& p_world_place, ExpertConfig config = {});

  // Restarts at phase rise (the next act() adopts the measured tcp as the commanded pose).
  void reset();

  // The controller that will execute the actions (non-owning; null: none). With it, every motion
  // step is checked with CartesianController::preview and shrunk until the controller executes it
  // exactly (no clamp, no joint-speed scaling, IK converged), so an action is the motion that follows
  // it; large turns spread over more steps. The episode runner (expert_rollout) sets the Simulator's.
  void set_controller(const CartesianController* controller) { controller_ = controller; }

  // The next action from the current state; advances the phase machine by one control step.
  Action act(const mjData* d);

  ExpertPhase phase() const { return phase_; }
  const char* phase_name() const { return expert_phase_name(phase_); }
  int step_index() const { return steps_; }
  const Eigen::Isometry3d& T_world_tcpCmd() const { return T_world_tcpCmd_; }
  // plan_from_measured: how often the phase machine went back to re-grasp a lost object.
  int recoveries() const { return recoveries_; }

  // Helpers on mjData, public for tests and the episode runner.
  Eigen::Isometry3d object_pose(const mjData* d) const;        // T_world_object
  Eigen::Vector3d object_centre_world(const mjData* d) const;  // object_center site
  bool object_touches_table(const mjData* d) const;
  // Which pads touch the object (contacts in mjData): {left, right}.
  std::array<bool, 2> pad_contacts(const mjData* d) const;
  bool robot_touches_object(const mjData* d) const;  // any robot geom (pads, fingers, links)

 private:
  Eigen::Matrix3d grasp_rotation(const Eigen::Isometry3d& T_world_grasp) const;
  // Side grasps' transit goal: the grasp orientation R_grasp turned about world z to point radial +
  // side_tilt_rad. Picks (and latches in R_grasp_) the closing-axis sign whose TILT pose is nearest
  // R_now; the caller's R_grasp is updated to that sign.
  Eigen::Matrix3d side_tilt_goal(Eigen::Matrix3d* R_grasp, double radial_rad, const Eigen::Matrix3d& R_now);
  // One step of the commanded pose towards (p, R), translation capped at step_m; true when reached.
  bool move_towards(const Eigen::Vector3d& p_goal, const Eigen::Matrix3d& R_goal, double step_m, Action& a);
  Action act_measured(const mjData* d);  // plan_from_measured
  void recover(const mjData* d);         // plan_from_measured: the object was lost, grasp it again
  bool executable(const Action& a) const;  // by the controller's preview (true without a controller)
  bool closing_grasps(const mjData* d) const;  // funnel: closing here, then lifting, holds the object
  void enter(ExpertPhase p);
  bool robot_touches_table(const mjData* d) const;
  void plan_side_tilt(const mjData* d);
  // Carry turn about world z for top-down grasps: psi0 unless the object would come within
  // base_keepout_m of the base axis (carry_clearance < 0), then the clearest of psi0 + k pi / 4.
  double carry_clearance(const mjData* d, const Eigen::Vector3d& p_tcp, double psi) const;
  double carry_yaw(const mjData* d, const Eigen::Vector3d& p_tcp, double psi0) const;
  double horizontal_extent(const mjData* d, int geom) const;

  const mjModel* m_;
  const CartesianController* controller_ = nullptr;
  TabletopIndices idx_;
  ExpertGrasp grasp_;
  Eigen::Vector3d p_world_place_;
  ExpertConfig cfg_;
  Eigen::Vector3d p_object_centre_ = Eigen::Vector3d::Zero();  // in the object frame
  double object_top_z_ = 0;  // highest point of the collision geoms, object frame (bound)
  double object_bottom_z_ = 0;

  ExpertPhase phase_ = ExpertPhase::kRise;
  bool started_ = false;
  bool rehearsal_ = false;  // this copy is rehearsing (no nested rehearsals)
  int steps_ = 0;
  int phase_steps_ = 0;
  Eigen::Isometry3d T_world_tcpCmd_ = Eigen::Isometry3d::Identity();
  Eigen::Matrix3d R_grasp_ = Eigen::Matrix3d::Identity();  // latched tool orientation at the grasp
  bool have_R_grasp_ = false;
  Eigen::Vector3d p_goal_ = Eigen::Vector3d::Zero();       // latched goals of some phases
  Eigen::Matrix3d R_carry_ = Eigen::Matrix3d::Identity();  // tool orientation while carrying
  double gripper_ = 1.0;
  double rest_z_ = 0;     // object frame z at the first act()
  int lifted_steps_ = 0;  // consecutive steps with the object held >= min_lifted_m up
  // plan_from_measured only:
  Eigen::Matrix3d R_hold_ = Eigen::Matrix3d::Identity();  // latched orientation (close .. lift, release ..)
  double z_carry_ = 0;    // carry height
  int untouched_steps_ = 0;  // consecutive steps without pad-object contact
  bool lifted_enough_ = false;  // held up min_lifted_steps in a row since the last grasp (funnel)
  int recoveries_ = 0;
};

}  // namespace spacevla::sim_backend
