<?xml version="1.0"?>
<!-- BROKEN: link 'arm' is moved by revolute joint 'elbow' but has no <inertial> -->
<robot name="broken" xmlns:flexarm="urn:flexarm">
  <link name="base"/>
  <link name="arm"/>
  <joint name="elbow" type="revolute">
    <parent link="base"/>
    <child link="arm"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="10"/>
  </joint>
</robot>
