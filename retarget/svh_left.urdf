<?xml version="1.0"?>
<!-- Schunk SVH (left), kinematics only, written by satdata for retargeting.
     Joint facts (names, parents, origins, axes, limits, mimic couplings) from dexsuite/dex-urdf, robots/hands/schunk_svh_hand/schunk_svh_hand_left.urdf.
     Upstream licence: that of dex-urdf.
     No meshes, inertia or collision geometry. -->
<robot name="svh_left">
  <link name="base_link"/>
  <link name="left_hand_base_link"/>
  <link name="left_hand_e1"/>
  <link name="left_hand_e2"/>
  <link name="left_hand_z"/>
  <link name="left_hand_a"/>
  <link name="left_hand_b"/>
  <link name="left_hand_c"/>
  <link name="left_hand_virtual_l"/>
  <link name="left_hand_l"/>
  <link name="left_hand_p"/>
  <link name="left_hand_t"/>
  <link name="left_hand_virtual_k"/>
  <link name="left_hand_k"/>
  <link name="left_hand_o"/>
  <link name="left_hand_s"/>
  <link name="left_hand_virtual_j"/>
  <link name="left_hand_j"/>
  <link name="left_hand_n"/>
  <link name="left_hand_r"/>
  <link name="left_hand_virtual_i"/>
  <link name="left_hand_i"/>
  <link name="left_hand_m"/>
  <link name="left_hand_q"/>
  <link name="thtip"/>
  <link name="fftip"/>
  <link name="mftip"/>
  <link name="rftip"/>
  <link name="lftip"/>
  <joint name="root_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 -1.57079"/>
    <parent link="base_link"/>
    <child link="left_hand_base_link"/>
  </joint>
  <joint name="left_hand_Thumb_Flexion" type="revolute">
    <origin xyz="0 0 0.04596" rpy="-1.57079 -0.6004 -1.57079"/>
    <parent link="left_hand_z"/>
    <child link="left_hand_a"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.9704" upper="0.0" effort="1000.0" velocity="1"/>
  </joint>
  <joint name="left_hand_Thumb_Opposition" type="revolute">
    <origin xyz="0.0169 0.02626 0" rpy="0 0.2618 1.571"/>
    <parent link="left_hand_e1"/>
    <child link="left_hand_z"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.9879" effort="1000.0" velocity="1"/>
  </joint>
  <joint name="left_hand_f4" type="fixed">
    <origin xyz="0 -0.01313 0" rpy="0 0 0"/>
    <parent link="left_hand_base_link"/>
    <child link="left_hand_e1"/>
  </joint>
  <joint name="left_hand_j5" type="revolute">
    <origin xyz="-0.0184 0.006 0.0375" rpy="0 0 0"/>
    <parent link="left_hand_e1"/>
    <child link="left_hand_e2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.98786" upper="0.0" effort="1000.0" velocity="1"/>
    <mimic joint="left_hand_Thumb_Opposition" multiplier="1" offset="0"/>
  </joint>
  <joint name="left_hand_j3" type="revolute">
    <origin xyz="0.0485 0 0" rpy="0 0 0"/>
    <parent link="left_hand_a"/>
    <child link="left_hand_b"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.98506" upper="0.0" effort="1000.0" velocity="1"/>
    <mimic joint="left_hand_Thumb_Flexion" multiplier="1.01511" offset="0"/>
  </joint>
  <joint name="left_hand_j4" type="revolute">
    <origin xyz="0.030 0 0" rpy="0 0 0"/>
    <parent link="left_hand_b"/>
    <child link="left_hand_c"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.406" upper="0" effort="1000.0" velocity="1"/>
    <mimic joint="left_hand_Thumb_Flexion" multiplier="1.44889" offset="0"/>
  </joint>
  <joint name="left_hand_Index_Finger_Distal" type="revolute">
    <origin xyz="0.04804 0 0" rpy="0 0 0"/>
    <parent link="left_hand_l"/>
    <child link="left_hand_p"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.334" effort="1000.0" velocity="1"/>
  </joint>
  <joint name="left_hand_Index_Finger_Proximal" type="revolute">
    <origin xyz="0 0 0" rpy="-1.5707 0 0"/>
    <parent link="left_hand_virtual_l"/>
    <child link="left_hand_l"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.79849" effort="1000.0" velocity="1"/>
  </joint>
  <joint name="left_hand_j14" type="revolute">
    <origin xyz="0.026 0 0" rpy="0 0 0"/>
    <parent link="left_hand_p"/>
    <child link="left_hand_t"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.394" effort="1000.0" velocity="1"/>
    <mimic joint="left_hand_Index_Finger_Distal" multiplier="1.0450" offset="0"/>
  </joint>
  <joint name="left_hand_Middle_Finger_Proximal" type="revolute">
    <origin xyz="0 0 0" rpy="-1.5707 0 0"/>
    <parent link="left_hand_virtual_k"/>
    <child link="left_hand_k"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.79849" effort="1000.0" velocity="1"/>
  </joint>
  <joint name="left_hand_Middle_Finger_Distal" type="revolute">
    <origin xyz="0.05004 0 0" rpy="0 0 0"/>
    <parent link="left_hand_k"/>
    <child link="left_hand_o"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.334" effort="1000.0" velocity="1"/>
  </joint>
  <joint name="left_hand_j15" type="revolute">
    <origin xyz="0.032 0 0" rpy="0 0 0"/>
    <parent link="left_hand_o"/>
    <child link="left_hand_s"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.334" effort="1000.0" velocity="1"/>
    <mimic joint="left_hand_Middle_Finger_Distal" multiplier="1.0454" offset="0"/>
  </joint>
  <joint name="left_hand_Ring_Finger" type="revolute">
    <origin xyz="0 0 0" rpy="1.5707 0 0"/>
    <parent link="left_hand_virtual_j"/>
    <child link="left_hand_j"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.98175" effort="1000.0" velocity="1"/>
  </joint>
  <joint name="left_hand_j12" type="revolute">
    <origin xyz="0.05004 0 0" rpy="0 0 0"/>
    <parent link="left_hand_j"/>
    <child link="left_hand_n"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.334" effort="1000.0" velocity="1"/>
    <mimic joint="left_hand_Ring_Finger" multiplier="1.3588" offset="0"/>
  </joint>
  <joint name="left_hand_j16" type="revolute">
    <origin xyz="0.032 0 0" rpy="0 0 0"/>
    <parent link="left_hand_n"/>
    <child link="left_hand_r"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.395" effort="1000.0" velocity="1"/>
    <mimic joint="left_hand_Ring_Finger" multiplier="1.42093" offset="0"/>
  </joint>
  <joint name="left_hand_Pinky" type="revolute">
    <origin xyz="0 0 0" rpy="1.5707 0 0"/>
    <parent link="left_hand_virtual_i"/>
    <child link="left_hand_i"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.98175" effort="1000.0" velocity="1"/>
  </joint>
  <joint name="left_hand_j13" type="revolute">
    <origin xyz="0.04454 0 0" rpy="0 0 0"/>
    <parent link="left_hand_i"/>
    <child link="left_hand_m"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.334" effort="1000.0" velocity="1"/>
    <mimic joint="left_hand_Pinky" multiplier="1.35880" offset="0"/>
  </joint>
  <joint name="left_hand_j17" type="revolute">
    <origin xyz="0.022 0 0" rpy="0 0 0"/>
    <parent link="left_hand_m"/>
    <child link="left_hand_q"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.3971" effort="1000.0" velocity="1"/>
    <mimic joint="left_hand_Pinky" multiplier="1.42307" offset="0"/>
  </joint>
  <joint name="left_hand_index_spread" type="revolute">
    <origin xyz="0.025 0 0.110" rpy="0 -1.5707 1.5707"/>
    <parent link="left_hand_e1"/>
    <child link="left_hand_virtual_l"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.28833" upper="0.0" effort="1000.0" velocity="1"/>
    <mimic joint="left_hand_Finger_Spread" multiplier="0.5" offset="0"/>
  </joint>
  <joint name="left_hand_middle_spread_dummy" type="fixed">
    <origin xyz="0 0 0.110" rpy="0 -1.5707 1.5707"/>
    <parent link="left_hand_e1"/>
    <child link="left_hand_virtual_k"/>
  </joint>
  <joint name="left_hand_ring_spread" type="revolute">
    <origin xyz="-0.003855 -0.006 0.0655" rpy="-1.5707 -1.5707 0"/>
    <parent link="left_hand_e2"/>
    <child link="left_hand_virtual_j"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.28833" upper="0.0" effort="1000.0" velocity="1"/>
    <mimic joint="left_hand_Finger_Spread" multiplier="0.5" offset="0"/>
  </joint>
  <joint name="left_hand_Finger_Spread" type="revolute">
    <origin xyz="-0.025355 -0.006 0.056" rpy="-1.5707 -1.5707 0"/>
    <parent link="left_hand_e2"/>
    <child link="left_hand_virtual_i"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.5829" upper="0.0" effort="1000.0" velocity="1"/>
  </joint>
  <joint name="thtip_joint" type="fixed">
    <origin xyz="0.0275 0.000 0.000" rpy="0.00000 -0.00000 0.00000"/>
    <parent link="left_hand_c"/>
    <child link="thtip"/>
  </joint>
  <joint name="fftip_joint" type="fixed">
    <origin xyz="0.014 0.000 0.000" rpy="0.00000 -0.00000 0.00000"/>
    <parent link="left_hand_t"/>
    <child link="fftip"/>
  </joint>
  <joint name="mftip_joint" type="fixed">
    <origin xyz="0.014 0.000 0.000" rpy="0.00000 -0.00000 0.00000"/>
    <parent link="left_hand_s"/>
    <child link="mftip"/>
  </joint>
  <joint name="rftip_joint" type="fixed">
    <origin xyz="0.014 0.000 0.000" rpy="0.00000 -0.00000 0.00000"/>
    <parent link="left_hand_r"/>
    <child link="rftip"/>
  </joint>
  <joint name="lftip_joint" type="fixed">
    <origin xyz="0.014 0.000 0.000" rpy="0.00000 -0.00000 0.00000"/>
    <parent link="left_hand_q"/>
    <child link="lftip"/>
  </joint>
</robot>
