<?xml version="1.0"?>
<!--
  SRLFJ: single rigid link on a flexible joint with a harmonic drive (Quanser rotary flexible
  joint module), thesis ch.3 §5.1. Horizontal plane (axis along z).

  The thesis gives the link inertia j_L = 0.209 kg m^2 about the joint and the link length
  l = 0.223 m. A uniform bar of 1.0 kg and length l (1.0 * 0.223^2 / 3 = 0.016576 kg m^2 about
  the joint) carries a tip load of mass m_t at l:
  with 0.0005 kg m^2 about its own centre:
      0.209 = 0.016576 + 0.0005 + m_t 0.223^2  =>  m_t = 3.859396 kg.
  Motor: j_m = 0.0110 kg m^2 link side; stiffness k = 10.3 N m/rad (low setting: 3.93).
  The gear ratio is not given for this module; it uses the same motor and harmonic drive as
  the TRLFJ shoulder (identical K_t = 8.92 N m/A and j_m), so N = 80.
  Motor viscous damping c_m = 3.26 N m s/rad and the fitted friction map of ch.3 eq.10 come in
  through the srlfj friction preset (viscous = 3.26 / 2.93 for v > 0 / v < 0).
-->
<robot name="srlfj" xmlns:flexarm="urn:flexarm">
  <link name="base"/>
  <link name="link">
    <inertial>
      <origin xyz="0.1115 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="0.00419408" iyz="0" izz="0.00414408"/>
    </inertial>
  </link>
  <link name="tip_load">
    <inertial>
      <mass value="3.859396"/>
      <inertia ixx="0.00025" ixy="0" ixz="0" iyy="0.00025" iyz="0" izz="0.0005"/>
    </inertial>
  </link>
  <joint name="joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="base"/>
    <child link="link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="20" velocity="10"/>
    <flexarm:compliance stiffness="10.3" damping="0"/>
    <flexarm:rotor inertia="0.0110" gear_ratio="80"/>
    <flexarm:friction model="lugre" preset="srlfj"/>
  </joint>
  <joint name="tip_mount" type="fixed">
    <origin xyz="0.223 0 0" rpy="0 0 0"/>
    <parent link="link"/>
    <child link="tip_load"/>
  </joint>
</robot>
