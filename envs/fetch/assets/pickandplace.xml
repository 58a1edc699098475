<!--
  mrbt-jax Fetch PickAndPlace scene, written for MuJoCo MJX (no Fetch meshes).

  Simplifications against Gymnasium-Robotics FetchPickAndPlace (each documented in
  envs/fetch/README.md):
  - the 7-DoF Fetch arm is replaced by a floating gripper on three slide joints (x, y, z), welded
    to a mocap body with Fetch's soft weld (solref 0.02 1, solimp 0.9 0.95 0.001); the gripper
    cannot rotate (Fetch's weld also holds the gripper orientation fixed); gravity is compensated
    on the gripper bodies (gravcomp) as the arm's inertia would carry it;
  - the workspace of the arm is replaced by clipping the mocap target to a box above the table
    (envs/fetch/core.py: WORKSPACE_LOW/HIGH);
  - collision geometry is primitive boxes and one plane; only four pairs collide (explicit
    <contact><pair>): each finger with the block, block-table, block-floor. The workspace clip
    keeps the fingers above the table and the palm above a resting block, so finger-table and
    palm-block pairs are left out (MJX evaluates every declared pair at every substep);
  - finger pads have friction 2 and a stiffer contact (solref 0.005) so that a 2 kg block (Fetch's
    mass) does not creep out of the 2000 N/m position-controlled fingers;
  - targets are mocap bodies holding one visual site each (no physics).
-->
<mujoco model="mrbt_fetch_pickandplace">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" iterations="5" ls_iterations="8" integrator="implicitfast" cone="pyramidal" impratio="10">
    <flag warmstart="enable"/>
  </option>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="2048"/>
  </visual>

  <default>
    <geom contype="0" conaffinity="0" friction="1 0.005 0.0001" solref="0.02 1" solimp="0.9 0.95 0.001"/>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.36 0.42" rgb2="0.26 0.30 0.36" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="8 8"/>
    <material name="table" rgba="0.62 0.52 0.40 1"/>
    <material name="gripper" rgba="0.35 0.35 0.40 1"/>
    <material name="finger" rgba="0.20 0.20 0.22 1"/>
    <material name="block" rgba="0.15 0.35 0.85 1"/>
  </asset>

  <worldbody>
    <light name="top" pos="1.3 0.75 2.5" dir="0 0 -1" diffuse="0.8 0.8 0.8"/>
    <camera name="front" pos="2.05 0.75 1.00" xyaxes="0 1 0 -0.514 0 0.857" fovy="50"/>
    <geom name="floor" type="plane" size="3 3 0.1" material="floor"/>
    <body name="table" pos="1.30 0.75 0.20">
      <geom name="table" type="box" size="0.25 0.35 0.20" material="table"/>
    </body>

    <body name="block" pos="1.25 0.85 0.425">
      <freejoint name="block"/>
      <geom name="block" type="box" size="0.025 0.025 0.025" mass="2" material="block"/>
      <site name="block" size="0.005" rgba="1 0 0 0"/>
    </body>

    <body name="mocap" mocap="true" pos="1.34193 0.74910 0.53473"/>

    <body name="gripper" pos="1.34193 0.74910 0.53473" gravcomp="1">
      <joint name="grip_x" type="slide" axis="1 0 0"/>
      <joint name="grip_y" type="slide" axis="0 1 0"/>
      <joint name="grip_z" type="slide" axis="0 0 1"/>
      <geom name="palm" type="box" pos="0 0 0.04" size="0.02 0.075 0.01" mass="4.0" material="gripper"/>
      <site name="grip" size="0.006" rgba="1 0 0 1"/>
      <body name="finger_l" gravcomp="1">
        <joint name="finger_l" type="slide" axis="0 1 0" range="0 0.05"/>
        <geom name="finger_l" type="box" pos="0 0.006 0.005" size="0.012 0.006 0.025" mass="0.5" material="finger"/>
      </body>
      <body name="finger_r" gravcomp="1">
        <joint name="finger_r" type="slide" axis="0 -1 0" range="0 0.05"/>
        <geom name="finger_r" type="box" pos="0 -0.006 0.005" size="0.012 0.006 0.025" mass="0.5" material="finger"/>
      </body>
    </body>

    <body name="target_green" mocap="true" pos="1.30 0.65 0.425">
      <site name="target_green" type="sphere" size="0.02" rgba="0.1 0.9 0.2 0.6"/>
    </body>
    <body name="target_yellow" mocap="true" pos="1.30 0.85 0.425">
      <site name="target_yellow" type="sphere" size="0.02" rgba="0.95 0.85 0.1 0.6"/>
    </body>
  </worldbody>

  <contact>
    <pair geom1="finger_l" geom2="block" solref="0.005 1" solimp="0.95 0.99 0.001" friction="2 2 0.005 0.0001 0.0001"/>
    <pair geom1="finger_r" geom2="block" solref="0.005 1" solimp="0.95 0.99 0.001" friction="2 2 0.005 0.0001 0.0001"/>
    <pair geom1="block" geom2="table"/>
    <pair geom1="block" geom2="floor"/>
  </contact>

  <equality>
    <weld name="grip_weld" body1="mocap" body2="gripper" solref="0.02 1" solimp="0.9 0.95 0.001"/>
  </equality>

  <actuator>
    <position name="finger_l" joint="finger_l" kp="2000" kv="200" ctrlrange="0 0.05"/>
    <position name="finger_r" joint="finger_r" kp="2000" kv="200" ctrlrange="0 0.05"/>
  </actuator>
</mujoco>
