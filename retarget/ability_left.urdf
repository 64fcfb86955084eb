<?xml version="1.0"?>
<!-- PSYONIC Ability Hand (left), kinematics only, written by satdata for retargeting.
     Joint facts (names, parents, origins, axes, limits, mimic couplings) from dexsuite/dex-urdf, robots/hands/ability_hand/ability_hand_left.urdf.
     Upstream licence: that of dex-urdf.
     No meshes, inertia or collision geometry. -->
<robot name="ability_left">
  <link name="base_link"/>
  <link name="base"/>
  <link name="thumb_base"/>
  <link name="thumb_L1"/>
  <link name="thumb_L2"/>
  <link name="thumb_tip"/>
  <link name="index_L1"/>
  <link name="index_L2"/>
  <link name="index_tip"/>
  <link name="middle_L1"/>
  <link name="middle_L2"/>
  <link name="middle_tip"/>
  <link name="ring_L1"/>
  <link name="ring_L2"/>
  <link name="ring_tip"/>
  <link name="pinky_L1"/>
  <link name="pinky_L2"/>
  <link name="pinky_tip"/>
  <joint name="base_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 -1.57079"/>
    <parent link="base_link"/>
    <child link="base"/>
  </joint>
  <joint name="wrist2thumb" type="fixed">
    <origin xyz="24.0476665e-3 3.78124745e-3 32.32964923e-3" rpy="3.14148426 0.08848813 3.14036612"/>
    <parent link="base"/>
    <child link="thumb_base"/>
  </joint>
  <joint name="thumb_q1" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 3.330437"/>
    <parent link="thumb_base"/>
    <child link="thumb_L1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951" upper="0" effort="1.2" velocity="40.338888721"/>
  </joint>
  <joint name="thumb_q2" type="revolute">
    <origin xyz="27.8283501e-3 0 -14.7507000e-3" rpy="4.450589592585541 0 0"/>
    <parent link="thumb_L1"/>
    <child link="thumb_L2"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="2.0943951" effort="6.0" velocity="8.0677777442"/>
  </joint>
  <joint name="thumb_tip_joint" type="fixed">
    <origin xyz="0.065 0.016 0" rpy="0 0 0"/>
    <parent link="thumb_L2"/>
    <child link="thumb_tip"/>
  </joint>
  <joint name="index_q1" type="revolute">
    <origin xyz="-9.49e-3 -13.04e-3 -62.95e-3" rpy="-1.982050 1.284473 -2.090591"/>
    <parent link="thumb_base"/>
    <child link="index_L1"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="2.0943951" effort="6.0" velocity="8.0677777442"/>
  </joint>
  <joint name="index_q2" type="revolute">
    <origin xyz="38.472723e-3 3.257695e-3 0.000000e-3" rpy="0 0 0.084474"/>
    <parent link="index_L1"/>
    <child link="index_L2"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="2.6586" effort="6.0" velocity="8.0677777442"/>
    <mimic joint="index_q1" multiplier="1.05851325" offset="0.72349796"/>
  </joint>
  <joint name="index_tip_joint" type="fixed">
    <origin xyz="0.035 -0.018 0" rpy="0 0 0"/>
    <parent link="index_L2"/>
    <child link="index_tip"/>
  </joint>
  <joint name="middle_q1" type="revolute">
    <origin xyz="9.653191e-3 -15.310271e-3 -67.853949e-3" rpy="-1.860531 1.308458 -1.896217"/>
    <parent link="thumb_base"/>
    <child link="middle_L1"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="2.0943951" effort="6.0" velocity="8.0677777442"/>
  </joint>
  <joint name="middle_q2" type="revolute">
    <origin xyz="38.472723e-3 3.257695e-3 0.000000" rpy="0 0 0.084474"/>
    <parent link="middle_L1"/>
    <child link="middle_L2"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="2.6586" effort="6.0" velocity="8.0677777442"/>
    <mimic joint="middle_q1" multiplier="1.05851325" offset="0.72349796"/>
  </joint>
  <joint name="middle_tip_joint" type="fixed">
    <origin xyz="0.035 -0.018 0" rpy="0 0 0"/>
    <parent link="middle_L2"/>
    <child link="middle_tip"/>
  </joint>
  <joint name="ring_q1" type="revolute">
    <origin xyz="29.954260e-3 -14.212492e-3 -67.286105e-3" rpy="-1.716598 1.321452 -1.675862"/>
    <parent link="thumb_base"/>
    <child link="ring_L1"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="2.0943951" effort="6.0" velocity="8.0677777442"/>
  </joint>
  <joint name="ring_q2" type="revolute">
    <origin xyz="38.472723e-3 3.257695e-3 0.000000" rpy="0 0 0.084474"/>
    <parent link="ring_L1"/>
    <child link="ring_L2"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="2.6586" effort="6.0" velocity="8.0677777442"/>
    <mimic joint="ring_q1" multiplier="1.05851325" offset="0.72349796"/>
  </joint>
  <joint name="ring_tip_joint" type="fixed">
    <origin xyz="0.035 -0.018 0" rpy="0 0 0"/>
    <parent link="ring_L2"/>
    <child link="ring_tip"/>
  </joint>
  <joint name="pinky_q1" type="revolute">
    <origin xyz="49.521293e-3 -11.004583e-3 -63.029065e-3" rpy="-1.765110 1.322220 -1.658383"/>
    <parent link="thumb_base"/>
    <child link="pinky_L1"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="2.0943951" effort="6.0" velocity="8.0677777442"/>
  </joint>
  <joint name="pinky_q2" type="revolute">
    <origin xyz="38.472723e-3 3.257695e-3 0.000000" rpy="0 0 0.084474"/>
    <parent link="pinky_L1"/>
    <child link="pinky_L2"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="2.6586" effort="6.0" velocity="8.0677777442"/>
    <mimic joint="pinky_q1" multiplier="1.05851325" offset="0.72349796"/>
  </joint>
  <joint name="pinky_tip_joint" type="fixed">
    <origin xyz="0.035 -0.018 0" rpy="0 0 0"/>
    <parent link="pinky_L2"/>
    <child link="pinky_tip"/>
  </joint>
</robot>
