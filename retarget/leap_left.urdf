<?xml version="1.0"?>
<!-- LEAP Hand (left), kinematics only, written by satdata for retargeting.
     Joint facts (names, parents, origins, axes, limits, mimic couplings) from dexsuite/dex-urdf, robots/hands/leap_hand/leap_hand_left.urdf.
     Upstream licence: that of dex-urdf.
     No meshes, inertia or collision geometry. -->
<robot name="leap_left">
  <link name="base"/>
  <link name="palm_lower_left"/>
  <link name="mcp_joint"/>
  <link name="pip"/>
  <link name="dip"/>
  <link name="fingertip"/>
  <link name="mcp_joint_2"/>
  <link name="pip_2"/>
  <link name="dip_2"/>
  <link name="fingertip_2"/>
  <link name="mcp_joint_3"/>
  <link name="pip_3"/>
  <link name="dip_3"/>
  <link name="fingertip_3"/>
  <link name="thumb_left_temp_base"/>
  <link name="thumb_pip"/>
  <link name="thumb_dip"/>
  <link name="thumb_fingertip"/>
  <link name="thumb_tip_head"/>
  <link name="index_tip_head"/>
  <link name="middle_tip_head"/>
  <link name="ring_tip_head"/>
  <joint name="base_joint" type="fixed">
    <origin xyz="0.015 0.055 0.17" rpy="0 -1.57079 0"/>
    <parent link="base"/>
    <child link="palm_lower_left"/>
  </joint>
  <joint name="0" type="revolute">
    <origin xyz="-0.0122 0.03810 0.01450" rpy="-1.57079 0 1.57079"/>
    <parent link="mcp_joint"/>
    <child link="pip"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.047" upper="1.047" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="1" type="revolute">
    <origin xyz="-0.0825 -0.0857 0.0078" rpy="1.57079 1.57079 0"/>
    <parent link="palm_lower_left"/>
    <child link="mcp_joint"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.314" upper="2.23" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="2" type="revolute">
    <origin xyz="0.015 0.0143 -0.013" rpy="1.57079 -1.57079 0"/>
    <parent link="pip"/>
    <child link="dip"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.506" upper="1.885" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="3" type="revolute">
    <origin xyz="0 -0.0361 0.0002" rpy="0 0 0"/>
    <parent link="dip"/>
    <child link="fingertip"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.366" upper="2.042" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="4" type="revolute">
    <origin xyz="-0.0122 0.0381 0.0145" rpy="-1.57079 0 1.57079"/>
    <parent link="mcp_joint_2"/>
    <child link="pip_2"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.047" upper="1.047" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="5" type="revolute">
    <origin xyz="-0.0825 -0.0403 0.0078" rpy="1.57079 1.57079 0"/>
    <parent link="palm_lower_left"/>
    <child link="mcp_joint_2"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.314" upper="2.23" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="6" type="revolute">
    <origin xyz="0.015 0.0143 -0.013" rpy="1.57079 -1.57079 0"/>
    <parent link="pip_2"/>
    <child link="dip_2"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.506" upper="1.885" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="7" type="revolute">
    <origin xyz="0 -0.0361 0.0002" rpy="0 0 0"/>
    <parent link="dip_2"/>
    <child link="fingertip_2"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.366" upper="2.042" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="8" type="revolute">
    <origin xyz="-0.0122 0.0381 0.0145" rpy="-1.57079 0 1.57079"/>
    <parent link="mcp_joint_3"/>
    <child link="pip_3"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.047" upper="1.047" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="9" type="revolute">
    <origin xyz="-0.0825 0.0051 0.0078" rpy="1.57079 1.57079 0"/>
    <parent link="palm_lower_left"/>
    <child link="mcp_joint_3"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.314" upper="2.23" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="10" type="revolute">
    <origin xyz="0.015 0.0143 -0.013" rpy="1.57079 -1.57079 0"/>
    <parent link="pip_3"/>
    <child link="dip_3"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.506" upper="1.885" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="11" type="revolute">
    <origin xyz="0 -0.03609 0.0002" rpy="0 0 0"/>
    <parent link="dip_3"/>
    <child link="fingertip_3"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.366" upper="2.042" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="12" type="revolute">
    <origin xyz="-0.1448 -0.0900 0.0049" rpy="0 1.57079 0"/>
    <parent link="palm_lower_left"/>
    <child link="thumb_left_temp_base"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-2.094" upper="0.349" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="13" type="revolute">
    <origin xyz="0 -0.0143 -0.013" rpy="-1.57079 -1.57079 0"/>
    <parent link="thumb_left_temp_base"/>
    <child link="thumb_pip"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-2.443" upper="0.47" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="14" type="revolute">
    <origin xyz="0 0.0145 -0.017" rpy="-1.57079 0 0"/>
    <parent link="thumb_pip"/>
    <child link="thumb_dip"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.20" upper="1.90" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="15" type="revolute">
    <origin xyz="0 0.0466 0.0002" rpy="0 0 3.14159"/>
    <parent link="thumb_dip"/>
    <child link="thumb_fingertip"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.34" upper="1.88" effort="0.95" velocity="8.48"/>
  </joint>
  <joint name="thumb_tip" type="fixed">
    <origin xyz="0 -0.06 -0.015" rpy="0 0 0"/>
    <parent link="thumb_fingertip"/>
    <child link="thumb_tip_head"/>
  </joint>
  <joint name="index_tip" type="fixed">
    <origin xyz="0 -0.048 0.015" rpy="0 0 0"/>
    <parent link="fingertip"/>
    <child link="index_tip_head"/>
  </joint>
  <joint name="middle_tip" type="fixed">
    <origin xyz="0 -0.048 0.015" rpy="0 0 0"/>
    <parent link="fingertip_2"/>
    <child link="middle_tip_head"/>
  </joint>
  <joint name="ring_tip" type="fixed">
    <origin xyz="0 -0.048 0.015" rpy="0 0 0"/>
    <parent link="fingertip_3"/>
    <child link="ring_tip_head"/>
  </joint>
</robot>
