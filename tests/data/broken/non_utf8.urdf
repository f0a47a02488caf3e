<?xml version="1.0"?>
<!-- BROKEN: a byte 0xE9 (Latin-1 e-acute, not UTF-8) in a link name on line 5 -->
<robot name="broken" xmlns:flexarm="urn:flexarm">
  <link name="base"/>
  <link name="armé">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="base"/>
    <child link="armé"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="10"/>
    <flexarm:compliance stiffness="10" damping="0"/>
    <flexarm:rotor inertia="0.01" gear_ratio="50"/>
  </joint>
</robot>
