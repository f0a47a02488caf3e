<?xml version="1.0"?>
<!-- BROKEN: a <collision> has no <geometry> (line 10) -->
<robot name="broken" xmlns:flexarm="urn:flexarm">
  <link name="base"/>
  <link name="arm">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0"/>
    </collision>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="base"/>
    <child link="arm"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="10"/>
    <flexarm:compliance stiffness="10" damping="0"/>
    <flexarm:rotor inertia="0.01" gear_ratio="50"/>
  </joint>
</robot>
