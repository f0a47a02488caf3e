<?xml version="1.0"?>
<!--
  PUMA 560 with harmonic-drive compliance and LuGre joint friction (6 DOF, 3-D, gravity).

  Kinematic and inertial parameters: the standard-DH PUMA 560 model of Corke's Robotics
  Toolbox (mdl_puma560), which takes the link masses, centres of mass and inertias from
  B. Armstrong, O. Khatib, J. Burdick, "The explicit dynamic model and inertial parameters of
  the PUMA 560 arm", Proc. IEEE ICRA 1986, pp. 510-518, and the motor inertias Jm and gear
  ratios G from the same source (Corke & Armstrong-Helouvry 1994).
    DH:   d = [0 0 0.15005 0.4318 0 0] m, a = [0 0.4318 0.0203 0 0 0] m,
          alpha = [pi/2 0 -pi/2 pi/2 -pi/2 0]
    m   = [0 17.4 4.8 0.82 0.34 0.09] kg
    r   = [0 0 0; -0.3638 0.006 0.2275; -0.0203 -0.0141 0.070; 0 0.019 0; 0 0 0; 0 0 0.032] m
          (centres of mass in the DH link frames)
    I   = diag [0 0.35 0; 0.13 0.524 0.539; 0.066 0.086 0.0125; 1.8e-3 1.3e-3 1.8e-3;
          0.3e-3 0.4e-3 0.3e-3; 0.15e-3 0.15e-3 0.04e-3] kg m^2 (about the centres of mass)
    Jm  = [200 200 200 33 33 33] e-6 kg m^2 (motor side), |G| = [62.61 107.8 53.71 76.04 71.92 76.69]
  Changes: link 1's inertia diag(0, 0.35, 0) violates the triangle inequality (a modelling
  shortcut: only the axial term matters for joint 1); its two transverse moments are set to
  0.175 so that the tensor is physical (they carry no load in the dynamics of joint 1).
  Link 3's published diag(0.066, 0.086, 0.0125) also violates it (0.066 + 0.0125 < 0.086);
  its Iyy is lowered to the bound 0.0785.
  The gear ratios' signs (motor direction) do not matter here and are taken positive.
  Link-side rotor inertia J = Jm G^2. Harmonic-drive stiffnesses k (not in the source) are
  typical of such drives: 8000 8000 4000 N m/rad on joints 1-3, with light spring damping.
  The wrist joints 4-6 are rigid: their reflected rotor inertias (~0.2 kg m^2) exceed the
  wrist links' (1e-3 ... 4e-5 kg m^2) by up to 5000x, so a compliant wrist would ring at
  0.15-0.8 kHz, beyond any 1-10 kHz controller's reach.
  Friction: LuGre scaled from the thesis shoulder fit (trlfj_shoulder) — not measured PUMA data.

  URDF frames: link i's frame is DH frame i-1 turned by the joint angle (so every joint axis is
  z and the joint origin is the fixed part Tz(d) Tx(a) Rx(alpha) of the previous DH link);
  inertial origins carry the DH frame of each link.
-->
<robot name="puma560_flex" xmlns:flexarm="urn:flexarm">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.000000 0.000000 0.000000" rpy="1.5707963268 0 0"/>
      <mass value="0"/>
      <inertia ixx="0.175" ixy="0" ixz="0" iyy="0.35" iyz="0" izz="0.175"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.068000 0.006000 0.227500" rpy="0.0000000000 0 0"/>
      <mass value="17.4"/>
      <inertia ixx="0.13" ixy="0" ixz="0" iyy="0.524" iyz="0" izz="0.539"/>
    </inertial>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0.000000 0.070000 0.164150" rpy="-1.5707963268 0 0"/>
      <mass value="4.8"/>
      <inertia ixx="0.066" ixy="0" ixz="0" iyy="0.0785" iyz="0" izz="0.0125"/>
    </inertial>
  </link>
  <link name="link4">
    <inertial>
      <origin xyz="0.000000 0.000000 0.450800" rpy="1.5707963268 0 0"/>
      <mass value="0.82"/>
      <inertia ixx="0.0018" ixy="0" ixz="0" iyy="0.0013" iyz="0" izz="0.0018"/>
    </inertial>
  </link>
  <link name="link5">
    <inertial>
      <origin xyz="0.000000 0.000000 0.000000" rpy="-1.5707963268 0 0"/>
      <mass value="0.34"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0003"/>
    </inertial>
  </link>
  <link name="link6">
    <inertial>
      <origin xyz="0.000000 0.000000 0.032000" rpy="0.0000000000 0 0"/>
      <mass value="0.09"/>
      <inertia ixx="0.00015" ixy="0" ixz="0" iyy="0.00015" iyz="0" izz="4e-05"/>
    </inertial>
  </link>
  <link name="tool"/>
  <joint name="j1" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="200" velocity="5"/>
    <flexarm:compliance stiffness="8000.0" damping="16.000"/>
    <flexarm:rotor inertia="0.784030" gear_ratio="62.6111"/>
    <flexarm:friction model="lugre" preset="trlfj_shoulder" sigma0="1e5" sigma1="560.01"/>
  </joint>
  <joint name="j2" type="revolute">
    <origin xyz="0 0 0" rpy="1.5707963268 0 0"/>
    <parent link="link1"/>
    <child link="link2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="200" velocity="5"/>
    <flexarm:compliance stiffness="8000.0" damping="16.000"/>
    <flexarm:rotor inertia="2.324815" gear_ratio="107.815"/>
    <flexarm:friction model="lugre" preset="trlfj_shoulder" sigma0="1e5" sigma1="964.33"/>
  </joint>
  <joint name="j3" type="revolute">
    <origin xyz="0.4318 0 0" rpy="0.0000000000 0 0"/>
    <parent link="link2"/>
    <child link="link3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="200" velocity="5"/>
    <flexarm:compliance stiffness="4000.0" damping="8.000"/>
    <flexarm:rotor inertia="0.576873" gear_ratio="53.7063"/>
    <flexarm:friction model="lugre" preset="trlfj_shoulder" sigma0="1e5" sigma1="480.36"/>
  </joint>
  <joint name="j4" type="revolute">
    <origin xyz="0.0203 0 0.15005" rpy="-1.5707963268 0 0"/>
    <parent link="link3"/>
    <child link="link4"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="200" velocity="5"/>
    <flexarm:rotor inertia="0.190791" gear_ratio="76.0364"/>
    <flexarm:friction model="lugre" preset="trlfj_shoulder" sigma0="1e5" sigma1="276.25"/>
  </joint>
  <joint name="j5" type="revolute">
    <origin xyz="0 0 0.4318" rpy="1.5707963268 0 0"/>
    <parent link="link4"/>
    <child link="link5"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="200" velocity="5"/>
    <flexarm:rotor inertia="0.170706" gear_ratio="71.923"/>
    <flexarm:friction model="lugre" preset="trlfj_shoulder" sigma0="1e5" sigma1="261.31"/>
  </joint>
  <joint name="j6" type="revolute">
    <origin xyz="0 0 0" rpy="-1.5707963268 0 0"/>
    <parent link="link5"/>
    <child link="link6"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="200" velocity="5"/>
    <flexarm:rotor inertia="0.194065" gear_ratio="76.686"/>
    <flexarm:friction model="lugre" preset="trlfj_shoulder" sigma0="1e5" sigma1="278.61"/>
  </joint>
  <joint name="tool_mount" type="fixed">
    <origin xyz="0 0 0" rpy="0.0000000000 0 0"/>
    <parent link="link6"/>
    <child link="tool"/>
  </joint>
</robot>
