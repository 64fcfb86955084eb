<?xml version="1.0"?>
<!-- Robotera xHand (right), kinematics only, written by satdata for retargeting.
     Joint facts (origins, axes, limits) from the public xHand description (right hand).
     Root frame: x toward the palm side, z from the wrist toward the fingertips, y from the
     little finger toward the thumb. -->
<robot name="xhand_right">
  <link name="right_hand_link"/>
  <link name="right_hand_thumb_bend_link"/>
  <link name="right_hand_thumb_rota_link1"/>
  <link name="right_hand_thumb_rota_link2"/>
  <link name="right_hand_thumb_rota_tip"/>
  <link name="right_hand_index_bend_link"/>
  <link name="right_hand_index_rota_link1"/>
  <link name="right_hand_index_rota_link2"/>
  <link name="right_hand_index_rota_tip"/>
  <link name="right_hand_mid_link1"/>
  <link name="right_hand_mid_link2"/>
  <link name="right_hand_mid_tip"/>
  <link name="right_hand_ring_link1"/>
  <link name="right_hand_ring_link2"/>
  <link name="right_hand_ring_tip"/>
  <link name="right_hand_pinky_link1"/>
  <link name="right_hand_pinky_link2"/>
  <link name="right_hand_pinky_tip"/>
  <joint name="right_hand_thumb_bend_joint" type="revolute">
    <origin xyz="0.0095 0.0228 0.0305" rpy="0 0 0"/>
    <parent link="right_hand_link"/>
    <child link="right_hand_thumb_bend_link"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="1.832" effort="1.1" velocity="8.63"/>
  </joint>
  <joint name="right_hand_thumb_rota_joint1" type="revolute">
    <origin xyz="0.0083177 0.028599 -0.00178" rpy="0 0.2618 -0.0407"/>
    <parent link="right_hand_thumb_bend_link"/>
    <child link="right_hand_thumb_rota_link1"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.698" upper="1.745" effort="1.1" velocity="8.63"/>
  </joint>
  <joint name="right_hand_thumb_rota_joint2" type="revolute">
    <origin xyz="0 0.0553 0" rpy="0 0 0"/>
    <parent link="right_hand_thumb_rota_link1"/>
    <child link="right_hand_thumb_rota_link2"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.745" effort="1.1" velocity="8.63"/>
  </joint>
  <joint name="right_hand_thumb_rota_joint3" type="fixed">
    <origin xyz="0 0.0502276 0" rpy="0 0 0"/>
    <parent link="right_hand_thumb_rota_link2"/>
    <child link="right_hand_thumb_rota_tip"/>
  </joint>
  <joint name="right_hand_index_bend_joint" type="revolute">
    <origin xyz="0.0065 0.0265 0.0899" rpy="0 0 0"/>
    <parent link="right_hand_link"/>
    <child link="right_hand_index_bend_link"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-0.174" upper="0.174" effort="1.1" velocity="8.63"/>
  </joint>
  <joint name="right_hand_index_joint1" type="revolute">
    <origin xyz="0 0 0.0178" rpy="0 0 0"/>
    <parent link="right_hand_index_bend_link"/>
    <child link="right_hand_index_rota_link1"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1.919" effort="1.1" velocity="8.63"/>
  </joint>
  <joint name="right_hand_index_joint2" type="revolute">
    <origin xyz="0 0 0.0558" rpy="0 0 0"/>
    <parent link="right_hand_index_rota_link1"/>
    <child link="right_hand_index_rota_link2"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1.919" effort="1.1" velocity="8.63"/>
  </joint>
  <joint name="right_hand_index_rota_joint3" type="fixed">
    <origin xyz="0 0 0.0422483" rpy="0 0 0"/>
    <parent link="right_hand_index_rota_link2"/>
    <child link="right_hand_index_rota_tip"/>
  </joint>
  <joint name="right_hand_mid_joint1" type="revolute">
    <origin xyz="0.0065 0.004 0.1082" rpy="0 0 0"/>
    <parent link="right_hand_link"/>
    <child link="right_hand_mid_link1"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1.919" effort="1.1" velocity="8.63"/>
  </joint>
  <joint name="right_hand_mid_joint2" type="revolute">
    <origin xyz="0 0 0.0558" rpy="0 0 0"/>
    <parent link="right_hand_mid_link1"/>
    <child link="right_hand_mid_link2"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1.919" effort="1.1" velocity="8.63"/>
  </joint>
  <joint name="right_hand_mid_joint3" type="fixed">
    <origin xyz="0 0 0.042248" rpy="0 0 0"/>
    <parent link="right_hand_mid_link2"/>
    <child link="right_hand_mid_tip"/>
  </joint>
  <joint name="right_hand_ring_joint1" type="revolute">
    <origin xyz="0.0065 -0.016 0.1052" rpy="0 0 0"/>
    <parent link="right_hand_link"/>
    <child link="right_hand_ring_link1"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1.919" effort="1.1" velocity="8.63"/>
  </joint>
  <joint name="right_hand_ring_joint2" type="revolute">
    <origin xyz="0 0 0.0558" rpy="0 0 0"/>
    <parent link="right_hand_ring_link1"/>
    <child link="right_hand_ring_link2"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1.919" effort="1.1" velocity="8.63"/>
  </joint>
  <joint name="right_hand_ring_joint3" type="fixed">
    <origin xyz="0 0 0.0422483" rpy="0 0 0"/>
    <parent link="right_hand_ring_link2"/>
    <child link="right_hand_ring_tip"/>
  </joint>
  <joint name="right_hand_pinky_joint1" type="revolute">
    <origin xyz="0.0065 -0.036 0.1022" rpy="0 0 0"/>
    <parent link="right_hand_link"/>
    <child link="right_hand_pinky_link1"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1.919" effort="1.1" velocity="8.63"/>
  </joint>
  <joint name="right_hand_pinky_joint2" type="revolute">
    <origin xyz="0 0 0.0558" rpy="0 0 0"/>
    <parent link="right_hand_pinky_link1"/>
    <child link="right_hand_pinky_link2"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1.919" effort="1.1" velocity="8.63"/>
  </joint>
  <joint name="right_hand_pinky_joint3" type="fixed">
    <origin xyz="0 0 0.0422483" rpy="0 0 0"/>
    <parent link="right_hand_pinky_link2"/>
    <child link="right_hand_pinky_tip"/>
  </joint>
</robot>
