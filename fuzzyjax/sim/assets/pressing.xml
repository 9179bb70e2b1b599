<!--
  H-Man-like finger-pressing platform (fuzzyjax.sim.pressing).

  A planar gantry (slide joints x, y) carries a pressing axis (slide z) and a finger with a
  spherical tip and a 6-axis F/T sensor site at the finger mount.  The tip presses a fixed
  silicone block whose top surface is the plane z = 0.  The joint coordinates are the tip's
  position: qpos = (x, y, h) with h the height of the tip's lowest point above the surface.

  This file is a template: fuzzyjax.sim.pressing.build_model overwrites sizes, masses, gains,
  the time step and the block's solref/solimp from the PressingConfig (values here are only
  placeholders that keep the file loadable on its own).  Only the tip and the block collide
  (every other geom has contype = conaffinity = 0); the tip has solmix = 0 so the contact
  takes the block's solimp, its positive solref loses the element-wise minimum against
  the block's direct (negative) solref, and its zero friction loses the element-wise maximum,
  so only the block's material parameters count.
-->
<mujoco model="pressing">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" cone="pyramidal" solver="Newton"
          iterations="20" ls_iterations="8" gravity="0 0 -9.81"/>

  <default>
    <geom contype="0" conaffinity="0" density="0"/>
    <joint type="slide" armature="0" damping="0" limited="false"/>
    <position ctrllimited="false"/>
  </default>

  <worldbody>
    <geom name="block" type="box" size="0.06 0.04 0.01" pos="0 0 -0.01" rgba="0.9 0.6 0.5 1"
          contype="1" conaffinity="1" condim="3" friction="0.3 0.005 0.0001"
          solref="-1000 -10" solimp="0.1 0.95 0.01 0.5 2"/>

    <body name="carriage_x" pos="0 0 0" gravcomp="1">
      <joint name="x" axis="1 0 0" damping="100"/>
      <inertial pos="0 0 0.1" mass="2.0" diaginertia="0.01 0.01 0.01"/>
      <body name="carriage_y" pos="0 0 0" gravcomp="1">
        <joint name="y" axis="0 1 0" damping="100"/>
        <inertial pos="0 0 0.1" mass="1.0" diaginertia="0.005 0.005 0.005"/>
        <body name="z_stage" pos="0 0 0" gravcomp="1">
          <joint name="z" axis="0 0 1" damping="300"/>
          <inertial pos="0 0 0.06" mass="0.5" diaginertia="0.001 0.001 0.001"/>
          <body name="finger" pos="0 0 0.005" gravcomp="1">
            <inertial pos="0 0 0.015" mass="0.02" diaginertia="2e-6 2e-6 2e-6"/>
            <geom name="finger_shaft" type="capsule" fromto="0 0 0.004 0 0 0.03" size="0.003"
                  rgba="0.3 0.3 0.35 1"/>
            <geom name="tip" type="sphere" size="0.005" rgba="0.2 0.2 0.8 1"
                  contype="1" conaffinity="1" solmix="0" friction="0 0 0"/>
            <site name="ft" pos="0 0 0.03" size="0.004"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="x" joint="x" kp="20000"/>
    <position name="y" joint="y" kp="20000"/>
    <position name="z" joint="z" kp="100000"/>
  </actuator>

  <sensor>
    <force name="ft_force" site="ft"/>
    <torque name="ft_torque" site="ft"/>
    <accelerometer name="ft_acc" site="ft"/>
  </sensor>
</mujoco>
