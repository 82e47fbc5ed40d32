<!--
  UR3 (CB3) arm with a two-finger parallel gripper, for MuJoCo 2.2.2. Written by hand from the
  published UR3 numbers in docs/DESIGN.md section 8 (standard DH, link masses, joint torques and speeds);
  nothing here is copied from another MJCF.

  Include this file from a scene (<include file="../robots/ur3_robot.xml"/> at the top level of the
  scene's <mujoco>; MuJoCo 2.2.2 resolves include paths, nested ones too, relative to the folder of
  the top-level file it loads, so include this file, not ur3.xml), or load ur3.xml, which is this file plus simulation options. The scene must use
  radians (this file sets <compiler angle="radian"/>) and metres. The robot base is at the world origin,
  z up.

  Kinematic convention (checked by tests/sim_backend/model/ur3_model_test.cpp):
    Standard DH, T_{i-1,i} = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i), with
      d     = [0.1519, 0, 0, 0.11235, 0.08535, 0.0819]
      a     = [0, -0.24365, -0.21325, 0, 0, 0]
      alpha = [pi/2, 0, 0, pi/2, -pi/2, 0]
    Body k (k = 1..6) is DH frame k-1 rotated by its joint about its own z axis: every hinge is at
    its body origin with axis 0 0 1, and body k+1 sits at pos = (a_k, 0, d_k), quat = Rx(alpha_k) in
    body k. So with all joints at zero MuJoCo's and DH's frames coincide, and the `flange` site (pos
    0 0 d6 in wrist_3_link) IS the DH flange frame (z out of the tool flange), with no constant
    offset. qpos of the six arm joints equals the DH joint angles (UR zero offsets are all zero).
    quat Rx(+pi/2) = (0.7071068 0.7071068 0 0), Rx(-pi/2) = (0.7071068 -0.7071068 0 0).

  Collision bits: every robot geom has contype=2 conaffinity=1, so robot geoms never collide with
  each other (no self-collision) but do collide with default world/object geoms (contype=1
  conaffinity=1). Objects meant to be grasped keep the defaults.

  Gripper: two prismatic fingers slide along the flange y axis (finger_left_joint along +y,
  finger_right_joint along -y), each q in [0, 0.0425] m. Each pad's inner face sits at y = +-q, so the
  gap between the pads is width = q_left + q_right in [0, 0.085] m. An equality keeps q_right =
  q_left; the fixed tendon `gripper_width` has length q_left + q_right = width. The ONE actuator
  `gripper` takes ctrl in [0 = closed, 1 = open] and pulls the tendon towards
      width_target = 0.085 * ctrl   (tendon force = 4000 N/m * (width_target - width),
                                     limited to +-40 N, i.e. at most 40 N squeeze per finger;
                                     the full 40 N on anything wider than 1 cm when closing).
  Finger damping 50 N s/m caps the finger speed near 0.8 m/s; a full stroke takes about 0.1 s.
  The `tcp` site is centred between the pads (0.08 m beyond the flange along flange z), same
  orientation as the flange.

  Arm actuators: PD position servos, force = kp (ctrl - q) - kv qdot (MuJoCo `general` actuators,
  gainprm kp, biasprm "0 -kp -kv"), with forcerange = the UR3 joint torques 56/56/28/12/12/12 Nm and
  ctrlrange = the joint range (+-2 pi). kv = 33/78/30/7/7/4 N m s/rad makes each joint's servo about
  0.8 of critically damped at the working posture: with kp alone (damping ratio ~0.15 at the
  shoulder) every change of speed rang on for several control steps and a step's tcp motion differed
  from its action by up to 3 mm; the Cartesian controller feeds the velocity forward through
  (damping + kv) / kp, so a steady motion is tracked without lag. Joint damping = torque / max speed
  (180 deg/s for joints 1-3, 360 deg/s for the wrists), so a saturated joint moves at about its rated
  speed (gravity can push it ~25 % past that; the controller should limit speed itself);
  armature stands in for the reflected rotor inertia and keeps the servos stable at
  timestep 0.002.
-->
<mujoco model="ur3_robot">
  <compiler angle="radian"/>

  <default>
    <default class="ur3">
      <joint type="hinge" axis="0 0 1" limited="true" range="-6.283185307 6.283185307"/>
      <geom contype="2" conaffinity="1" condim="3" friction="1 0.005 0.0001" rgba="0.7 0.72 0.75 1"/>
      <position ctrllimited="true" forcelimited="true" ctrlrange="-6.283185307 6.283185307"/>
      <default class="ur3_big">
        <joint damping="17.8" armature="0.1"/>
      </default>
      <default class="ur3_elbow">
        <joint damping="8.9" armature="0.05"/>
      </default>
      <default class="ur3_wrist">
        <joint damping="1.9" armature="0.02"/>
      </default>
      <default class="ur3_cap">
        <geom rgba="0.25 0.45 0.75 1"/>
      </default>
      <default class="ur3_finger">
        <joint type="slide" limited="true" range="0 0.0425" damping="50" armature="0.01"/>
        <geom type="box" rgba="0.2 0.2 0.2 1"/>
      </default>
      <default class="ur3_pad">
        <geom type="box" condim="4" friction="1 0.01 0.0001" solref="0.004 1" solimp="0.95 0.99 0.001"
              size="0.011 0.004 0.02" rgba="0.9 0.5 0.1 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base_link" childclass="ur3">
      <!-- base housing; the base is fixed to the world at the origin -->
      <geom name="base_geom" class="ur3_cap" type="cylinder" size="0.064 0.025" pos="0 0 0.025"/>

      <body name="shoulder_link">
        <joint name="shoulder_pan_joint" class="ur3_big"/>
        <inertial pos="0 -0.02 0.12" mass="2.0" diaginertia="0.00341 0.00341 0.00203"/>
        <geom name="shoulder_geom" type="cylinder" size="0.045 0.05" pos="0 0 0.1"/>
        <!-- joint-2 motor housing along the shoulder-lift axis (body -y) -->
        <geom name="shoulder_motor_geom" class="ur3_cap" type="cylinder" fromto="0 0.04 0.1519 0 -0.07 0.1519" size="0.045"/>

        <body name="upper_arm_link" pos="0 0 0.1519" quat="0.7071067811865476 0.7071067811865476 0 0">
          <joint name="shoulder_lift_joint" class="ur3_big"/>
          <inertial pos="-0.121825 0 0.1198" mass="3.42" diaginertia="0.00346 0.01865 0.01865"/>
          <geom name="upper_arm_geom" type="capsule" fromto="-0.035 0 0.1198 -0.21 0 0.1198" size="0.038"/>
          <geom name="elbow_motor_geom" class="ur3_cap" type="cylinder" fromto="-0.24365 0 0.07 -0.24365 0 0.155" size="0.04"/>

          <body name="forearm_link" pos="-0.24365 0 0">
            <joint name="elbow_joint" class="ur3_elbow"/>
            <inertial pos="-0.106625 0 0.0273" mass="1.26" diaginertia="0.00077 0.00516 0.00516"/>
            <geom name="forearm_geom" type="capsule" fromto="-0.04 0 0.0273 -0.185 0 0.0273" size="0.032"/>

            <body name="wrist_1_link" pos="-0.21325 0 0">
              <joint name="wrist_1_joint" class="ur3_wrist"/>
              <inertial pos="0 0 0.09" mass="0.8" diaginertia="0.00063 0.00063 0.00041"/>
              <geom name="wrist_1_geom" class="ur3_cap" type="cylinder" fromto="0 0 0.0 0 0 0.1" size="0.032"/>

              <body name="wrist_2_link" pos="0 0 0.11235" quat="0.7071067811865476 0.7071067811865476 0 0">
                <joint name="wrist_2_joint" class="ur3_wrist"/>
                <inertial pos="0 0 0.06" mass="0.8" diaginertia="0.00063 0.00063 0.00041"/>
                <geom name="wrist_2_geom" class="ur3_cap" type="cylinder" fromto="0 0 0.035 0 0 0.085" size="0.032"/>

                <body name="wrist_3_link" pos="0 0 0.08535" quat="0.7071067811865476 -0.7071067811865476 0 0">
                  <joint name="wrist_3_joint" class="ur3_wrist"/>
                  <inertial pos="0 0 0.06" mass="0.35" diaginertia="0.000136 0.000136 0.000179"/>
                  <geom name="wrist_3_geom" type="cylinder" fromto="0 0 0.04 0 0 0.0819" size="0.032"/>
                  <!-- DH flange frame (identical by construction, see the header comment) -->
                  <site name="flange" pos="0 0 0.0819" size="0.005" rgba="1 0 0 1"/>

                  <body name="gripper_base" pos="0 0 0.0819">
                    <inertial pos="0 0 0.025" mass="0.3" diaginertia="0.000485 0.000153 0.000513"/>
                    <geom name="gripper_palm_geom" type="box" size="0.015 0.065 0.025" pos="0 0 0.025" rgba="0.2 0.2 0.2 1"/>
                    <site name="tcp" pos="0 0 0.08" size="0.005" rgba="0 1 0 1"/>

                    <body name="finger_left">
                      <joint name="finger_left_joint" class="ur3_finger" axis="0 1 0"/>
                      <inertial pos="0 0.01 0.075" mass="0.1" diaginertia="2e-5 2e-5 2e-5"/>
                      <geom name="finger_left_geom" class="ur3_finger" size="0.011 0.005 0.025" pos="0 0.013 0.075"/>
                      <geom name="pad_left" class="ur3_pad" pos="0 0.004 0.08"/>
                    </body>
                    <body name="finger_right">
                      <joint name="finger_right_joint" class="ur3_finger" axis="0 -1 0"/>
                      <inertial pos="0 -0.01 0.075" mass="0.1" diaginertia="2e-5 2e-5 2e-5"/>
                      <geom name="finger_right_geom" class="ur3_finger" size="0.011 0.005 0.025" pos="0 -0.013 0.075"/>
                      <geom name="pad_right" class="ur3_pad" pos="0 -0.004 0.08"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- length = gap between the pads' inner faces (m) -->
    <fixed name="gripper_width">
      <joint joint="finger_left_joint" coef="1"/>
      <joint joint="finger_right_joint" coef="1"/>
    </fixed>
  </tendon>

  <equality>
    <!-- q_right = q_left: the fingers move symmetrically about the tcp -->
    <joint name="finger_mirror" joint1="finger_right_joint" joint2="finger_left_joint" polycoef="0 1 0 0 0"
           solref="0.005 1"/>
  </equality>

  <actuator>
    <general name="shoulder_pan"  class="ur3" joint="shoulder_pan_joint"  gainprm="2000"  biastype="affine" biasprm="0 -2000 -33" forcerange="-56 56"/>
    <general name="shoulder_lift" class="ur3" joint="shoulder_lift_joint" gainprm="6000"  biastype="affine" biasprm="0 -6000 -78" forcerange="-56 56"/>
    <general name="elbow"         class="ur3" joint="elbow_joint"         gainprm="3000"  biastype="affine" biasprm="0 -3000 -30" forcerange="-28 28"/>
    <general name="wrist_1"       class="ur3" joint="wrist_1_joint"       gainprm="1000"  biastype="affine" biasprm="0 -1000 -7" forcerange="-12 12"/>
    <general name="wrist_2"       class="ur3" joint="wrist_2_joint"       gainprm="1000"  biastype="affine" biasprm="0 -1000 -7" forcerange="-12 12"/>
    <general name="wrist_3"       class="ur3" joint="wrist_3_joint"       gainprm="500"   biastype="affine" biasprm="0 -500 -4" forcerange="-12 12"/>
    <!-- ctrl in [0 closed, 1 open]: tendon force = 340*ctrl - 4000*width = 4000*(0.085*ctrl - width) -->
    <general name="gripper" tendon="gripper_width" ctrllimited="true" ctrlrange="0 1"
             forcelimited="true" forcerange="-40 40"
             gaintype="fixed" gainprm="340" biastype="affine" biasprm="0 -4000 0"/>
  </actuator>
</mujoco>
