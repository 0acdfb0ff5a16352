<!--
  3-DOF Cartesian (x, y, z) calligraphy brush robot: the stand-in for the paper's hardware.
  A stacked gantry: the x carriage carries the y carriage, which carries the z carriage with the
  brush. Each axis is a slide joint with viscous and Coulomb friction, driven by a force motor
  (gear 1: ctrl is the actuator force in N). The paper (a plane at z = 0) is enabled only for the
  follower; its contact stiffness and damping are set from N/m and N s/m by robot_model.py.
  Physics timestep 100 us: the paper's control period.
-->
<mujoco model="brush_robot">
  <compiler angle="radian"/>
  <option timestep="1e-4" integrator="implicitfast" cone="elliptic" gravity="0 0 -9.81"/>
  <default>
    <joint type="slide" limited="true" armature="0"/>
    <geom contype="0" conaffinity="0" rgba="0.6 0.6 0.65 1"/>
  </default>
  <worldbody>
    <geom name="paper" type="plane" pos="0 0 0" size="0.3 0.3 0.01" rgba="0.95 0.93 0.85 1"
          contype="1" conaffinity="1" priority="1" friction="0.3 0.005 0.0001"
          solref="-1000 -10" solimp="0.9 0.9 0.001 0.5 2"/>
    <body name="x_carriage" pos="0 0 0.10">
      <joint name="x" axis="1 0 0" range="-0.02 0.22" damping="3.0" frictionloss="0.2"/>
      <geom name="x_carriage" type="box" size="0.03 0.03 0.01" mass="0.5"/>
      <body name="y_carriage" pos="0 0 0">
        <joint name="y" axis="0 1 0" range="-0.02 0.22" damping="2.5" frictionloss="0.15"/>
        <geom name="y_carriage" type="box" size="0.02 0.02 0.01" mass="0.4"/>
        <body name="z_carriage" pos="0 0 -0.1">
          <joint name="z" axis="0 0 1" range="-0.02 0.08" damping="2.0" frictionloss="0.1"/>
          <geom name="brush_holder" type="cylinder" pos="0 0 0.04" size="0.01 0.03" mass="0.25"/>
          <!-- the brush tip: its lowest point is the tool position (z = 0 touches the paper) -->
          <geom name="brush_tip" type="sphere" pos="0 0 0.005" size="0.005" mass="0.05"
                contype="1" conaffinity="1" rgba="0.1 0.1 0.1 1"/>
          <site name="tip" pos="0 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="x" joint="x" gear="1" ctrllimited="true" ctrlrange="-60 60"/>
    <motor name="y" joint="y" gear="1" ctrllimited="true" ctrlrange="-60 60"/>
    <motor name="z" joint="z" gear="1" ctrllimited="true" ctrlrange="-60 60"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="0.05 0.05 0.03"/>
  </keyframe>
</mujoco>
