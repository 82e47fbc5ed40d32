<!--
  Stand-alone UR3 + parallel gripper model: the robot (ur3_robot.xml, which documents the DH
  convention, the collision bits and the gripper ctrl mapping) plus the simulation options the
  project uses for friction grasps in MuJoCo 2.2.2. Scenes that include ur3_robot.xml should copy
  this <option> block.
-->
<mujoco model="ur3">
  <compiler angle="radian"/>
  <!-- 2.2.2 has no implicitfast; implicit integrates joint damping implicitly. Elliptic cones,
       impratio 10 and noslip iterations make box-pad friction grasps hold without welds. -->
  <option timestep="0.002" integrator="implicit" cone="elliptic" impratio="10" noslip_iterations="5"
          gravity="0 0 -9.81"/>
  <include file="ur3_robot.xml"/>
</mujoco>
