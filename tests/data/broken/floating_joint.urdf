<?xml version="1.0"?>
<!-- BROKEN: joint type 'floating' is valid URDF but not supported by flexarm -->
<robot name="broken" xmlns:flexarm="urn:flexarm">
  <link name="base"/>
  <link name="arm">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="elbow" type="floating">
    <parent link="base"/>
    <child link="arm"/>
    <axis xyz="0 0 1"/>
  </joint>
</robot>
