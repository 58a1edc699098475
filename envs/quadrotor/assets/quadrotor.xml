<!--
  A 1 kg quadrotor in X configuration, written for mrbt-jax (envs/quadrotor).

  Constants (facts taken from AirSim's published "generic quad" parameters, the vehicle of the
  paper's transfer study; AirSim docs / MultiRotorParams + RotorParams, no code carried over):
    total mass 1.0 kg, of which 4 motor assemblies of 0.055 kg at the arm ends
    arm length 0.2275 m (rotor centre to body centre), arms at +-45 deg (X frame), rotors 0.025 m above the body
    body box 0.180 x 0.110 x 0.040 m (the remaining 0.78 kg)
    propeller diameter 0.2286 m (9 in), max 6396.667 rpm, C_T = 0.109919, C_P = 0.040164, air 1.225 kg/m^3
      -> max thrust per rotor  C_T rho n^2 D^4          = 4.1794 N  (n = rev/s; thrust/weight 1.70)
      -> max drag torque       C_P rho n^2 D^5 / (2 pi) = 0.05556 N m, i.e. 0.013293 N m per N of thrust
  Inertia is computed by MuJoCo from the box and the four motor masses (AirSim builds it the same way):
    Ixx = 0.00673, Iyy = 0.00805, Izz = 0.01432 kg m^2 about the centre of mass, 5.5 mm above the box centre (envs/quadrotor/model.py reads them from the compiled model).
  Motor lag: a first-order filter on each rotor's thrust, tau = 0.03 s (filterexact). AirSim's own
    control-signal filter constant is 0.005 s; measured thrust responses of 9-10 in propellers on
    brushless motors take tens of milliseconds, so 0.03 s is the conservative (slower) choice.
  Contacts are off: flight is collision-free physics, and collisions with the map's obstacle volumes
  are detected geometrically (envs/quadrotor/world.py), the same on MuJoCo's C engine and on MJX.

  Rotor order and spin (seen from above, x forward, y left):
    0 front-left (+x,+y)  CW seen from above -> reaction torque +z
    1 rear-left  (-x,+y)  CCW                -> reaction torque -z
    2 rear-right (-x,-y)  CW                 -> +z
    3 front-right(+x,-y)  CCW                -> -z
-->
<mujoco model="quadrotor">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="0.005" gravity="0 0 -9.81" density="0" viscosity="0" integrator="Euler">
    <flag contact="disable"/>
  </option>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <light pos="0 0 40" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="100 100 0.1" rgba="0.75 0.78 0.72 1"/>
    <body name="drone" pos="0 0 5">
      <freejoint name="drone"/>
      <geom name="core" type="box" size="0.09 0.055 0.02" mass="0.78" rgba="0.2 0.2 0.25 1"/>
      <geom name="motor0" type="cylinder" size="0.02 0.015" pos=" 0.160867  0.160867 0.025" mass="0.055" rgba="0.1 0.1 0.1 1"/>
      <geom name="motor1" type="cylinder" size="0.02 0.015" pos="-0.160867  0.160867 0.025" mass="0.055" rgba="0.1 0.1 0.1 1"/>
      <geom name="motor2" type="cylinder" size="0.02 0.015" pos="-0.160867 -0.160867 0.025" mass="0.055" rgba="0.1 0.1 0.1 1"/>
      <geom name="motor3" type="cylinder" size="0.02 0.015" pos=" 0.160867 -0.160867 0.025" mass="0.055" rgba="0.1 0.1 0.1 1"/>
      <geom name="arm_a" type="capsule" fromto=" 0.160867  0.160867 0.01 -0.160867 -0.160867 0.01" size="0.008" mass="0" rgba="0.3 0.3 0.3 1"/>
      <geom name="arm_b" type="capsule" fromto="-0.160867  0.160867 0.01  0.160867 -0.160867 0.01" size="0.008" mass="0" rgba="0.3 0.3 0.3 1"/>
      <geom name="prop0" type="cylinder" size="0.1143 0.002" pos=" 0.160867  0.160867 0.045" mass="0" rgba="0.9 0.3 0.3 0.4"/>
      <geom name="prop1" type="cylinder" size="0.1143 0.002" pos="-0.160867  0.160867 0.045" mass="0" rgba="0.6 0.6 0.6 0.4"/>
      <geom name="prop2" type="cylinder" size="0.1143 0.002" pos="-0.160867 -0.160867 0.045" mass="0" rgba="0.6 0.6 0.6 0.4"/>
      <geom name="prop3" type="cylinder" size="0.1143 0.002" pos=" 0.160867 -0.160867 0.045" mass="0" rgba="0.9 0.3 0.3 0.4"/>
      <site name="rotor0" pos=" 0.160867  0.160867 0.025"/>
      <site name="rotor1" pos="-0.160867  0.160867 0.025"/>
      <site name="rotor2" pos="-0.160867 -0.160867 0.025"/>
      <site name="rotor3" pos=" 0.160867 -0.160867 0.025"/>
      <site name="imu" pos="0 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <!-- force = act (N) along the rotor axis plus act * 0.013293 N m of drag torque about it;
         act follows ctrl with tau = 0.03 s; ctrl in [0, 4.1794] N -->
    <general name="rotor0" site="rotor0" gear="0 0 1 0 0  0.013293" dyntype="filterexact" dynprm="0.03"
             gaintype="fixed" gainprm="1" biastype="none" ctrllimited="true" ctrlrange="0 4.1794"/>
    <general name="rotor1" site="rotor1" gear="0 0 1 0 0 -0.013293" dyntype="filterexact" dynprm="0.03"
             gaintype="fixed" gainprm="1" biastype="none" ctrllimited="true" ctrlrange="0 4.1794"/>
    <general name="rotor2" site="rotor2" gear="0 0 1 0 0  0.013293" dyntype="filterexact" dynprm="0.03"
             gaintype="fixed" gainprm="1" biastype="none" ctrllimited="true" ctrlrange="0 4.1794"/>
    <general name="rotor3" site="rotor3" gear="0 0 1 0 0 -0.013293" dyntype="filterexact" dynprm="0.03"
             gaintype="fixed" gainprm="1" biastype="none" ctrllimited="true" ctrlrange="0 4.1794"/>
  </actuator>
</mujoco>
