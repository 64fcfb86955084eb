<?xml version="1.0"?>
<!-- Wonik Allegro Hand (left), kinematics only, written by satdata for retargeting.
     Joint facts (names, parents, origins, axes, limits, mimic couplings) from dexsuite/dex-urdf, robots/hands/allegro_hand/allegro_hand_left.urdf.
     Upstream licence: that of dex-urdf.
     No meshes, inertia or collision geometry. -->
<robot name="allegro_left">
  <link name="base_link"/>
  <link name="palm"/>
  <link name="wrist"/>
  <link name="link_0.0"/>
  <link name="link_1.0"/>
  <link name="link_2.0"/>
  <link name="link_3.0"/>
  <link name="link_3.0_tip"/>
  <link name="link_4.0"/>
  <link name="link_5.0"/>
  <link name="link_6.0"/>
  <link name="link_7.0"/>
  <link name="link_7.0_tip"/>
  <link name="link_8.0"/>
  <link name="link_9.0"/>
  <link name="link_10.0"/>
  <link name="link_11.0"/>
  <link name="link_11.0_tip"/>
  <link name="link_12.0"/>
  <link name="link_13.0"/>
  <link name="link_14.0"/>
  <link name="link_15.0"/>
  <link name="link_15.0_tip"/>
  <joint name="palm_joint" type="fixed">
    <origin xyz="0 0 -0.065" rpy="0.00000 -0.00000 0.00000"/>
    <parent link="base_link"/>
    <child link="palm"/>
  </joint>
  <joint name="wrist_joint" type="fixed">
    <origin xyz="0 0 -0.03" rpy="0 0 0"/>
    <parent link="palm"/>
    <child link="wrist"/>
  </joint>
  <joint name="joint_0.0" type="revolute">
    <origin xyz="0 0.0435 -0.001542" rpy="-0.08726646255 0 0"/>
    <parent link="base_link"/>
    <child link="link_0.0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.47" upper="0.47" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_1.0" type="revolute">
    <origin xyz="0 0 0.0164" rpy="0 0 0"/>
    <parent link="link_0.0"/>
    <child link="link_1.0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.196" upper="1.61" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_2.0" type="revolute">
    <origin xyz="0 0 0.054" rpy="0 0 0"/>
    <parent link="link_1.0"/>
    <child link="link_2.0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.174" upper="1.709" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_3.0" type="revolute">
    <origin xyz="0 0 0.0384" rpy="0 0 0"/>
    <parent link="link_2.0"/>
    <child link="link_3.0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.227" upper="1.618" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_3.0_tip" type="fixed">
    <origin xyz="0 0 0.0387" rpy="0 0 0"/>
    <parent link="link_3.0"/>
    <child link="link_3.0_tip"/>
  </joint>
  <joint name="joint_4.0" type="revolute">
    <origin xyz="0 0 0.0007" rpy="0.0 0 0"/>
    <parent link="base_link"/>
    <child link="link_4.0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.47" upper="0.47" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_5.0" type="revolute">
    <origin xyz="0 0 0.0164" rpy="0 0 0"/>
    <parent link="link_4.0"/>
    <child link="link_5.0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.196" upper="1.61" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_6.0" type="revolute">
    <origin xyz="0 0 0.054" rpy="0 0 0"/>
    <parent link="link_5.0"/>
    <child link="link_6.0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.174" upper="1.709" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_7.0" type="revolute">
    <origin xyz="0 0 0.0384" rpy="0 0 0"/>
    <parent link="link_6.0"/>
    <child link="link_7.0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.227" upper="1.618" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_7.0_tip" type="fixed">
    <origin xyz="0 0 0.0387" rpy="0 0 0"/>
    <parent link="link_7.0"/>
    <child link="link_7.0_tip"/>
  </joint>
  <joint name="joint_8.0" type="revolute">
    <origin xyz="0 -0.0435 -0.001542" rpy="0.08726646255 0 0"/>
    <parent link="base_link"/>
    <child link="link_8.0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.47" upper="0.47" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_9.0" type="revolute">
    <origin xyz="0 0 0.0164" rpy="0 0 0"/>
    <parent link="link_8.0"/>
    <child link="link_9.0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.196" upper="1.61" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_10.0" type="revolute">
    <origin xyz="0 0 0.054" rpy="0 0 0"/>
    <parent link="link_9.0"/>
    <child link="link_10.0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.174" upper="1.709" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_11.0" type="revolute">
    <origin xyz="0 0 0.0384" rpy="0 0 0"/>
    <parent link="link_10.0"/>
    <child link="link_11.0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.227" upper="1.618" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_11.0_tip" type="fixed">
    <origin xyz="0 0 0.0387" rpy="0 0 0"/>
    <parent link="link_11.0"/>
    <child link="link_11.0_tip"/>
  </joint>
  <joint name="joint_12.0" type="revolute">
    <origin xyz="-0.0182 -0.019333 -0.045987" rpy="0 -1.65806278845 1.5707963259"/>
    <parent link="base_link"/>
    <child link="link_12.0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.263" upper="1.396" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_13.0" type="revolute">
    <origin xyz="-0.027 0.005 0.0399" rpy="0 0 0"/>
    <parent link="link_12.0"/>
    <child link="link_13.0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.105" upper="1.163" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_14.0" type="revolute">
    <origin xyz="0 0 0.0177" rpy="0 0 0"/>
    <parent link="link_13.0"/>
    <child link="link_14.0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.189" upper="1.644" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_15.0" type="revolute">
    <origin xyz="0 0 0.0514" rpy="0 0 0"/>
    <parent link="link_14.0"/>
    <child link="link_15.0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.162" upper="1.719" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_15.0_tip" type="fixed">
    <origin xyz="0 0 0.0543" rpy="0 0 0"/>
    <parent link="link_15.0"/>
    <child link="link_15.0_tip"/>
  </joint>
</robot>
