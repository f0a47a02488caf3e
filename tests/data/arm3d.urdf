<?xml version="1.0"?>
<!-- A 3-D test arm: non-parallel axes, offsets, products of inertia, a prismatic joint, geared
     rotors on compliant and rigid joints. Used only by the tests. -->
<robot name="arm3d" xmlns:flexarm="urn:flexarm">
  <link name="base"/>
  <link name="l1">
    <inertial>
      <origin xyz="0.02 0.01 0.15" rpy="0.1 0.2 0.3"/>
      <mass value="2.0"/>
      <inertia ixx="0.02" ixy="0.001" ixz="-0.002" iyy="0.025" iyz="0.0015" izz="0.01"/>
    </inertial>
  </link>
  <link name="l2">
    <inertial>
      <origin xyz="0.2 0.0 0.03" rpy="0 0.1 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.004" ixy="0.0002" ixz="0" iyy="0.03" iyz="0.0001" izz="0.031"/>
    </inertial>
  </link>
  <link name="l3">
    <inertial>
      <origin xyz="0.15 0.02 0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.002" ixy="0" ixz="0.0001" iyy="0.01" iyz="0" izz="0.011"/>
    </inertial>
  </link>
  <link name="l4">
    <inertial>
      <origin xyz="0.0 0.0 0.02" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0002"/>
    </inertial>
  </link>
  <joint name="j1" type="revolute">
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="5"/>
    <flexarm:compliance stiffness="400" damping="0"/>
    <flexarm:rotor inertia="0.05" gear_ratio="50"/>
  </joint>
  <joint name="j2" type="revolute">
    <origin xyz="0.05 0 0.3" rpy="1.5707963267948966 0 0"/>
    <parent link="l1"/><child link="l2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="5"/>
    <flexarm:compliance stiffness="300" damping="0"/>
    <flexarm:rotor inertia="0.04" gear_ratio="3"/>
  </joint>
  <joint name="j3" type="revolute">
    <origin xyz="0.4 0 0" rpy="0 0 0.3"/>
    <parent link="l2"/><child link="l3"/>
    <axis xyz="0 0.6 0.8"/>
    <limit lower="-3" upper="3" effort="50" velocity="5"/>
    <flexarm:rotor inertia="0.01" gear_ratio="2"/>
  </joint>
  <joint name="j4" type="prismatic">
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <parent link="l3"/><child link="l4"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="0.1" effort="50" velocity="1"/>
  </joint>
</robot>
