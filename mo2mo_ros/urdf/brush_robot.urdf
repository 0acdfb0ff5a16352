<?xml version="1.0"?>
<!-- Generated from brush_robot.xml by `generate_urdf` (mo2mo_ros.robots.urdf): do not edit; regenerate. -->
<robot name="brush_robot">
  <link name="base_link"/>
  <link name="x_carriage">
    <inertial>
      <origin xyz="0.0 0.0 0.0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00016666666666666666" ixy="0.0" ixz="0.0" iyy="0.00016666666666666666" iyz="0.0" izz="0.0003"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0"/>
      <geometry><box size="0.06 0.06 0.02"/></geometry>
      <material name="x_carriage"><color rgba="0.6 0.6 0.65 1.0"/></material>
    </visual>
  </link>
  <joint name="x" type="prismatic">
    <origin xyz="0.0 0.0 0.1"/>
    <parent link="base_link"/>
    <child link="x_carriage"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.02" upper="0.22" effort="60.0" velocity="1.0"/>
    <dynamics damping="3.0" friction="0.2"/>
  </joint>
  <link name="y_carriage">
    <inertial>
      <origin xyz="0.0 0.0 0.0"/>
      <mass value="0.4"/>
      <inertia ixx="6.666666666666667e-05" ixy="0.0" ixz="0.0" iyy="6.666666666666667e-05" iyz="0.0" izz="0.00010666666666666668"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0"/>
      <geometry><box size="0.04 0.04 0.02"/></geometry>
      <material name="y_carriage"><color rgba="0.6 0.6 0.65 1.0"/></material>
    </visual>
  </link>
  <joint name="y" type="prismatic">
    <origin xyz="0.0 0.0 0.0"/>
    <parent link="x_carriage"/>
    <child link="y_carriage"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.02" upper="0.22" effort="60.0" velocity="1.0"/>
    <dynamics damping="2.5" friction="0.15"/>
  </joint>
  <link name="z_carriage">
    <inertial>
      <origin xyz="0.0 0.0 0.03416666666666667"/>
      <mass value="0.3"/>
      <inertia ixx="0.00013279166666666666" ixy="0.0" ixz="0.0" iyy="0.00013279166666666666" iyz="0.0" izz="1.3000000000000001e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.04"/>
      <geometry><cylinder radius="0.01" length="0.06"/></geometry>
      <material name="brush_holder"><color rgba="0.6 0.6 0.65 1.0"/></material>
    </visual>
    <visual>
      <origin xyz="0.0 0.0 0.005"/>
      <geometry><sphere radius="0.005"/></geometry>
      <material name="brush_tip"><color rgba="0.1 0.1 0.1 1.0"/></material>
    </visual>
  </link>
  <joint name="z" type="prismatic">
    <origin xyz="0.0 0.0 -0.1"/>
    <parent link="y_carriage"/>
    <child link="z_carriage"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.02" upper="0.08" effort="60.0" velocity="1.0"/>
    <dynamics damping="2.0" friction="0.1"/>
  </joint>
  <link name="tip"/>
  <joint name="tip_fixed" type="fixed">
    <origin xyz="0.0 0.0 0.0"/>
    <parent link="z_carriage"/>
    <child link="tip"/>
  </joint>
</robot>
