<?xml version="1.0"?>
<!--
  Fixed-base ("gantry") lower body of a small humanoid: pelvis + two legs of five revolute
  joints each, kinematic order hip yaw (z) -> hip roll (x) -> hip pitch (y) -> knee pitch (y)
  -> ankle pitch (y). Frames: x forward, y left, z up; at q = 0 the legs hang straight down -z.
  Joint order in this file (right leg, then left) is lower_body_msgs_py.joints.ALL_JOINTS;
  Pinocchio and pybullet both number the joints in this order (test_description_fidelity.py).
  Why the two massless fixed "hip mount" joints: urdfdom (the parser Pinocchio uses) keeps a
  link's child joints sorted by joint NAME, not by file order, so "left_hip_yaw" would come
  before "right_hip_yaw". The mounts' names "pelvis_0_right_hip_mount" and
  "pelvis_1_left_hip_mount" sort right first; Pinocchio turns fixed joints into frames, and
  pybullet must load this file with p.URDF_MERGE_FIXED_LINKS so that its joint indices are
  the ten revolute joints only (lower_body_sim.physics does; without the flag the mounts are
  two extra fixed joints - map joints by name).

  Sources of the figures (a 1.2 m, 35 kg body):
  * Segment lengths, mass fractions, centre-of-mass locations and radii of gyration:
    D. A. Winter, "Biomechanics and Motor Control of Human Movement", 4th ed., Wiley 2009,
    Table 4.1 (anthropometric data) and Fig. 4.1 (segment lengths as fractions of height H):
      thigh  mass 0.100 M, length 0.245 H, COM 0.433 from proximal, rho_cg 0.323 L
      leg    mass 0.0465 M, length 0.246 H, COM 0.433 from proximal, rho_cg 0.302 L
      foot   mass 0.0145 M, length 0.152 H, width 0.055 H, ankle height 0.039 H
    scaled to H = 1.2 m, M = 35 kg. Hip joint centre 0.530 H = 0.636 m above the sole.
  * Robot-specific: hip actuator housings (motor + harmonic drive + bracket) 0.6 kg (yaw) and
    0.8 kg (roll/pitch), an engineering estimate for a maxon EC 45 flat motor with a
    Harmonic Drive CSF component set; hip centres 0.09 m either side of the midline
    (Winter's hip width is 0.191 H = 0.23 m).
  * Pelvis: everything above the hips (Winter's head-arms-trunk, 0.678 M = 23.7 kg, less the
    hip actuators carried by the legs): 20.930 kg, so that the total is 35.0 kg
    (legs 7.035 kg each).
  Inertias: each link's inertia tensor is about its centre of mass, axes parallel to the
  link frame (diagonal). Formulas are given per link: solid box Ixx = m(b^2+c^2)/12,
  Iyy = m(a^2+c^2)/12, Izz = m(a^2+b^2)/12 (a, b, c along x, y, z); solid cylinder about
  its axis z: Izz = m r^2/2, across: m(3r^2+h^2)/12; thigh and shank across-axis inertias
  from Winter's radius of gyration, I = m (rho_cg L)^2.

  Limits: position limits cover the paper's experiment (hip pitch -0.7875..0.7875, hip yaw
  -0.2625..1.75, hip roll 0..0.7875, knee 0..2.1, ankle -0.35..0.7 rad) with margin and a
  walking gait; both legs share the same numbers so the experiment runs on either leg.
  velocity = the motor's maximum permissible speed (10 000 rpm, maxon EC 45 flat) / eta;
  effort = the actuator's peak link torque eta K_T i_max (config/actuators.yaml).
  Joint damping and friction are zero here: the drive train (eta^2 B_a + B, Eq. 14 of the
  paper) is modelled by the actuator records, not by the URDF.
-->
<robot name="lower_body">
  <material name="trunk"><color rgba="0.55 0.57 0.62 1"/></material>
  <material name="actuator"><color rgba="0.15 0.15 0.18 1"/></material>
  <material name="link"><color rgba="0.80 0.82 0.85 1"/></material>
  <material name="foot"><color rgba="0.25 0.35 0.55 1"/></material>

  <!-- pelvis (fixed base, carries the upper-body mass): solid box 0.16 x 0.26 x 0.20 m centred
       0.05 m above the hip-yaw plane -->
  <link name="pelvis">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="20.93"/>
      <inertia ixx="0.187672" ixy="0" ixz="0" iyy="0.114417" iyz="0" izz="0.162556"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.16 0.26 0.2"/></geometry>
      <material name="trunk"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.16 0.26 0.2"/></geometry>
    </collision>
  </link>

  <!-- ===================== right leg ===================== -->
  <!-- fixed hip mount: the name "pelvis_0_right_hip_mount" sorts the right leg first (see the header) -->
  <joint name="pelvis_0_right_hip_mount" type="fixed">
    <parent link="pelvis"/>
    <child link="right_hip_mount"/>
    <origin xyz="0 -0.09 -0.05" rpy="0 0 0"/>
  </joint>
  <link name="right_hip_mount">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="right_hip_yaw" type="revolute">
    <parent link="right_hip_mount"/>
    <child link="right_hip_yaw_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="2" velocity="10.4720" effort="62.88"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <!-- hip yaw actuator housing: solid cylinder r 0.04 m, h 0.05 m: Ixx=Iyy=m(3r^2+h^2)/12,
       Izz=m r^2/2 -->
  <link name="right_hip_yaw_link">
    <inertial>
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.000365" ixy="0" ixz="0" iyy="0.000365" iyz="0" izz="0.00048"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.05"/></geometry>
      <material name="actuator"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.05"/></geometry>
    </collision>
  </link>
  <joint name="right_hip_roll" type="revolute">
    <parent link="right_hip_yaw_link"/>
    <child link="right_hip_roll_link"/>
    <origin xyz="0 0 -0.05" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" velocity="6.5450" effort="103.424"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <!-- hip roll/pitch actuator block (roll and pitch axes intersect): solid box 0.08 x 0.06 x
       0.06 m: Ixx=m(b^2+c^2)/12 etc. -->
  <link name="right_hip_roll_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.00048" ixy="0" ixz="0" iyy="0.000666667" iyz="0" izz="0.000666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.06 0.06"/></geometry>
      <material name="actuator"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.06 0.06"/></geometry>
    </collision>
  </link>
  <joint name="right_hip_pitch" type="revolute">
    <parent link="right_hip_roll_link"/>
    <child link="right_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.6" upper="1.2" velocity="8.7266" effort="96.96"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <!-- thigh: m = 0.100 x 35 kg, L = 0.245 x 1.2 m = 0.2940 m, COM 0.433 L from the hip,
       Ixx=Iyy=m(0.323 L)^2 (Winter radius of gyration about the COM), Izz=m r^2/2 (cylinder r
       0.05 m) -->
  <link name="right_thigh">
    <inertial>
      <origin xyz="0 0 -0.127302" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.0315622" ixy="0" ixz="0" iyy="0.0315622" iyz="0" izz="0.004375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.147" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.294"/></geometry>
      <material name="link"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.147" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.294"/></geometry>
    </collision>
  </link>
  <joint name="right_knee_pitch" type="revolute">
    <parent link="right_thigh"/>
    <child link="right_shank"/>
    <origin xyz="0 0 -0.294" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="2.4" velocity="8.7266" effort="96.96"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <!-- shank: m = 0.0465 x 35 kg, L = 0.246 x 1.2 m = 0.2952 m, COM 0.433 L from the knee,
       Ixx=Iyy=m(0.302 L)^2 (Winter), Izz=m r^2/2 (cylinder r 0.04 m) -->
  <link name="right_shank">
    <inertial>
      <origin xyz="0 0 -0.127822" rpy="0 0 0"/>
      <mass value="1.6275"/>
      <inertia ixx="0.012935" ixy="0" ixz="0" iyy="0.012935" iyz="0" izz="0.001302"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.1476" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.2952"/></geometry>
      <material name="link"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.1476" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.2952"/></geometry>
    </collision>
  </link>
  <joint name="right_ankle_pitch" type="revolute">
    <parent link="right_shank"/>
    <child link="right_foot"/>
    <origin xyz="0 0 -0.2952" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.8" upper="1" velocity="10.4720" effort="62.88"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <!-- foot: m = 0.0145 x 35 kg, solid box L 0.152H x W 0.055H x ankle height 0.039H = 0.1824 x
       0.0660 x 0.0468 m, Ixx=m(W^2+h^2)/12 etc. -->
  <link name="right_foot">
    <inertial>
      <origin xyz="0.04 0 -0.0234" rpy="0 0 0"/>
      <mass value="0.5075"/>
      <inertia ixx="0.000276851" ixy="0" ixz="0" iyy="0.00149966" iyz="0" izz="0.00159126"/>
    </inertial>
    <visual>
      <origin xyz="0.04 0 -0.0234" rpy="0 0 0"/>
      <geometry><box size="0.1824 0.066 0.0468"/></geometry>
      <material name="foot"/>
    </visual>
    <collision>
      <origin xyz="0.04 0 -0.0234" rpy="0 0 0"/>
      <geometry><box size="0.1824 0.066 0.0468"/></geometry>
    </collision>
  </link>

  <!-- ===================== left leg ===================== -->
  <!-- fixed hip mount: the name "pelvis_1_left_hip_mount" sorts the left leg second (see the header) -->
  <joint name="pelvis_1_left_hip_mount" type="fixed">
    <parent link="pelvis"/>
    <child link="left_hip_mount"/>
    <origin xyz="0 0.09 -0.05" rpy="0 0 0"/>
  </joint>
  <link name="left_hip_mount">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="left_hip_yaw" type="revolute">
    <parent link="left_hip_mount"/>
    <child link="left_hip_yaw_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="2" velocity="10.4720" effort="62.88"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <!-- hip yaw actuator housing: solid cylinder r 0.04 m, h 0.05 m: Ixx=Iyy=m(3r^2+h^2)/12,
       Izz=m r^2/2 -->
  <link name="left_hip_yaw_link">
    <inertial>
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.000365" ixy="0" ixz="0" iyy="0.000365" iyz="0" izz="0.00048"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.05"/></geometry>
      <material name="actuator"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.05"/></geometry>
    </collision>
  </link>
  <joint name="left_hip_roll" type="revolute">
    <parent link="left_hip_yaw_link"/>
    <child link="left_hip_roll_link"/>
    <origin xyz="0 0 -0.05" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" velocity="6.5450" effort="103.424"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <!-- hip roll/pitch actuator block (roll and pitch axes intersect): solid box 0.08 x 0.06 x
       0.06 m: Ixx=m(b^2+c^2)/12 etc. -->
  <link name="left_hip_roll_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.00048" ixy="0" ixz="0" iyy="0.000666667" iyz="0" izz="0.000666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.06 0.06"/></geometry>
      <material name="actuator"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.06 0.06"/></geometry>
    </collision>
  </link>
  <joint name="left_hip_pitch" type="revolute">
    <parent link="left_hip_roll_link"/>
    <child link="left_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.6" upper="1.2" velocity="8.7266" effort="96.96"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <!-- thigh: m = 0.100 x 35 kg, L = 0.245 x 1.2 m = 0.2940 m, COM 0.433 L from the hip,
       Ixx=Iyy=m(0.323 L)^2 (Winter radius of gyration about the COM), Izz=m r^2/2 (cylinder r
       0.05 m) -->
  <link name="left_thigh">
    <inertial>
      <origin xyz="0 0 -0.127302" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.0315622" ixy="0" ixz="0" iyy="0.0315622" iyz="0" izz="0.004375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.147" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.294"/></geometry>
      <material name="link"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.147" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.294"/></geometry>
    </collision>
  </link>
  <joint name="left_knee_pitch" type="revolute">
    <parent link="left_thigh"/>
    <child link="left_shank"/>
    <origin xyz="0 0 -0.294" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="2.4" velocity="8.7266" effort="96.96"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <!-- shank: m = 0.0465 x 35 kg, L = 0.246 x 1.2 m = 0.2952 m, COM 0.433 L from the knee,
       Ixx=Iyy=m(0.302 L)^2 (Winter), Izz=m r^2/2 (cylinder r 0.04 m) -->
  <link name="left_shank">
    <inertial>
      <origin xyz="0 0 -0.127822" rpy="0 0 0"/>
      <mass value="1.6275"/>
      <inertia ixx="0.012935" ixy="0" ixz="0" iyy="0.012935" iyz="0" izz="0.001302"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.1476" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.2952"/></geometry>
      <material name="link"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.1476" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.2952"/></geometry>
    </collision>
  </link>
  <joint name="left_ankle_pitch" type="revolute">
    <parent link="left_shank"/>
    <child link="left_foot"/>
    <origin xyz="0 0 -0.2952" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.8" upper="1" velocity="10.4720" effort="62.88"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <!-- foot: m = 0.0145 x 35 kg, solid box L 0.152H x W 0.055H x ankle height 0.039H = 0.1824 x
       0.0660 x 0.0468 m, Ixx=m(W^2+h^2)/12 etc. -->
  <link name="left_foot">
    <inertial>
      <origin xyz="0.04 0 -0.0234" rpy="0 0 0"/>
      <mass value="0.5075"/>
      <inertia ixx="0.000276851" ixy="0" ixz="0" iyy="0.00149966" iyz="0" izz="0.00159126"/>
    </inertial>
    <visual>
      <origin xyz="0.04 0 -0.0234" rpy="0 0 0"/>
      <geometry><box size="0.1824 0.066 0.0468"/></geometry>
      <material name="foot"/>
    </visual>
    <collision>
      <origin xyz="0.04 0 -0.0234" rpy="0 0 0"/>
      <geometry><box size="0.1824 0.066 0.0468"/></geometry>
    </collision>
  </link>
</robot>
