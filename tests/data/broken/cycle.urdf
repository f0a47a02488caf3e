<?xml version="1.0"?>
<!-- BROKEN: joints 'a_to_b' and 'b_to_a' form a cycle A -> B -> A (no root link) -->
<robot name="broken" xmlns:flexarm="urn:flexarm">
  <link name="A">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <link name="B">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="a_to_b" type="revolute">
    <parent link="A"/>
    <child link="B"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="10"/>
  </joint>
  <joint name="b_to_a" type="revolute">
    <parent link="B"/>
    <child link="A"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="10"/>
  </joint>
</robot>
