<?xml version="1.0"?>
<!-- BROKEN: LuGre friction with stiction = coulomb = 0: g(v) = 0, the bristle model divides by it -->
<robot name="broken" xmlns:flexarm="urn:flexarm">
  <link name="base"/>
  <link name="arm">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="base"/>
    <child link="arm"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="10"/>
    <flexarm:friction model="lugre" stiction="0" coulomb="0" stribeck_velocity="0.1"/>
  </joint>
</robot>
