<?xml version="1.0"?>
<!--
  TRLFJ: two rigid links on two flexible joints with harmonic drives (Quanser 2-DOF serial
  flexible joint), thesis ch.2 Table 2 and ch.4. Horizontal plane (axes along z).

  The thesis gives lumped inertias only: D = 0.2300 kg m^2 about the shoulder (both links and
  the elbow motor, arm stretched) and D = 0.0107 kg m^2 for the elbow link about the elbow;
  link lengths l = 0.223 m. Masses and centres of mass are chosen to reproduce both at the
  home configuration (q = 0):

  Elbow link: a uniform bar of length l with its centre of mass at l/2:
      D_e = m2 l^2 / 3 = 0.0107  =>  m2 = 3 * 0.0107 / 0.223^2 = 0.645499 kg,
      izz about the centre of mass = m2 l^2 / 12 = 0.002675 kg m^2.
  Elbow link about the shoulder at home: 0.002675 + m2 (l + l/2)^2 = 0.074900 kg m^2.
  Shoulder link: a uniform bar of 1.0 kg (m1 l^2 / 3 = 0.016576 kg m^2 about the shoulder).
  Elbow drive (motor + harmonic drive + encoder housing) on the shoulder link at the elbow,
  with 0.0012 kg m^2 about its own axis and mass m_d from
      0.2300 = 0.016576 + m_d l^2 + 0.0012 + 0.074900  =>  m_d = 2.761440 kg.
  (D_shoulder then falls with the elbow angle, as the physics demands; the thesis treated it
  as a constant.)

  Motors (link side, after the gear): J = 0.0110 / 0.0094 kg m^2, harmonic drive ratios
  80 / 100, spring stiffness K = 10.30 / 3.930 N m/rad (the other spring set: 7.93 / 2.94).
  Collision: a 2 cm capsule along each link (for contacts in rapier worlds).
  Joint friction: the thesis' fitted LuGre maps (thesis ch.2 eq.1–5) with the default bristle
  parameters of flexarm::friction (sigma0 = 1e5 N m/rad, sigma1 = 60 N m s/rad).
-->
<robot name="trlfj" xmlns:flexarm="urn:flexarm">
  <link name="base"/>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0.1115 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="0.00419408" iyz="0" izz="0.00414408"/>
    </inertial>
    <collision>
      <origin xyz="0.1115 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.02" length="0.223"/></geometry>
    </collision>
  </link>
  <link name="elbow_drive">
    <inertial>
      <mass value="2.761440"/>
      <inertia ixx="0.0008" ixy="0" ixz="0" iyy="0.0008" iyz="0" izz="0.0012"/>
    </inertial>
  </link>
  <link name="elbow_link">
    <inertial>
      <origin xyz="0.1115 0 0" rpy="0 0 0"/>
      <mass value="0.645499"/>
      <inertia ixx="5e-5" ixy="0" ixz="0" iyy="0.002700" iyz="0" izz="0.002675"/>
    </inertial>
    <collision>
      <origin xyz="0.1115 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.02" length="0.223"/></geometry>
    </collision>
  </link>
  <link name="tip"/>

  <joint name="shoulder" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="base"/>
    <child link="shoulder_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="20" velocity="10"/>
    <flexarm:compliance stiffness="10.30" damping="0"/>
    <flexarm:rotor inertia="0.0110" gear_ratio="80"/>
    <flexarm:friction model="lugre" preset="trlfj_shoulder"/>
  </joint>
  <joint name="elbow_drive_mount" type="fixed">
    <origin xyz="0.223 0 0" rpy="0 0 0"/>
    <parent link="shoulder_link"/>
    <child link="elbow_drive"/>
  </joint>
  <joint name="elbow" type="revolute">
    <origin xyz="0.223 0 0" rpy="0 0 0"/>
    <parent link="shoulder_link"/>
    <child link="elbow_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="5" velocity="10"/>
    <flexarm:compliance stiffness="3.930" damping="0"/>
    <flexarm:rotor inertia="0.0094" gear_ratio="100"/>
    <flexarm:friction model="lugre" preset="trlfj_elbow"/>
  </joint>
  <joint name="tip_mount" type="fixed">
    <origin xyz="0.223 0 0" rpy="0 0 0"/>
    <parent link="elbow_link"/>
    <child link="tip"/>
  </joint>

  <transmission name="shoulder_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_motor"><mechanicalReduction>80</mechanicalReduction></actuator>
  </transmission>
  <transmission name="elbow_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="elbow_motor"><mechanicalReduction>100</mechanicalReduction></actuator>
  </transmission>
</robot>
