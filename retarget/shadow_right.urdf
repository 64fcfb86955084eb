<?xml version="1.0"?>
<!-- Shadow Dexterous Hand (right), kinematics only, written by satdata for retargeting.
     Joint facts (names, parents, origins, axes, limits, mimic couplings) from dexsuite/dex-urdf, robots/hands/shadow_hand/shadow_hand_right.urdf.
     Upstream licence: GPL-3.0 (as dex-urdf states for this hand); this file is offered under the same terms.
     No meshes, inertia or collision geometry. -->
<robot name="shadow_right">
  <link name="world"/>
  <link name="forearm"/>
  <link name="wrist"/>
  <link name="palm"/>
  <link name="ee_link"/>
  <link name="imu"/>
  <link name="ffknuckle"/>
  <link name="ffproximal"/>
  <link name="ffmiddle"/>
  <link name="ffdistal"/>
  <link name="fftip"/>
  <link name="mfknuckle"/>
  <link name="mfproximal"/>
  <link name="mfmiddle"/>
  <link name="mfdistal"/>
  <link name="mftip"/>
  <link name="rfknuckle"/>
  <link name="rfproximal"/>
  <link name="rfmiddle"/>
  <link name="rfdistal"/>
  <link name="rftip"/>
  <link name="lfmetacarpal"/>
  <link name="lfknuckle"/>
  <link name="lfproximal"/>
  <link name="lfmiddle"/>
  <link name="lfdistal"/>
  <link name="lftip"/>
  <link name="thbase"/>
  <link name="thproximal"/>
  <link name="thhub"/>
  <link name="thmiddle"/>
  <link name="thdistal"/>
  <link name="thtip"/>
  <joint name="world_joint" type="fixed">
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 1.57079"/>
    <parent link="world"/>
    <child link="forearm"/>
  </joint>
  <joint name="WRJ2" type="revolute">
    <origin xyz="0 -0.010 0.21301" rpy="0 0 0"/>
    <parent link="forearm"/>
    <child link="wrist"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.523598775598" upper="0.174532925199" effort="10" velocity="2.0"/>
  </joint>
  <joint name="ee_fixed_joint" type="fixed">
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 -1.57079"/>
    <parent link="palm"/>
    <child link="ee_link"/>
  </joint>
  <joint name="WRJ1" type="revolute">
    <origin xyz="0 0 0.034" rpy="0 0 0"/>
    <parent link="wrist"/>
    <child link="palm"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.698131700798" upper="0.488692190558" effort="30" velocity="2.0"/>
  </joint>
  <joint name="palm_to_imu" type="fixed">
    <origin xyz="0.01785 0.00765 0.049125" rpy="-1.5707963 3.141592 0.0"/>
    <parent link="palm"/>
    <child link="imu"/>
  </joint>
  <joint name="FFJ4" type="revolute">
    <origin xyz="0.033 0 0.095" rpy="0 0 0"/>
    <parent link="palm"/>
    <child link="ffknuckle"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.349065850399" upper="0.349065850399" effort="2" velocity="2.0"/>
  </joint>
  <joint name="FFJ3" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="ffknuckle"/>
    <child link="ffproximal"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799387799" upper="1.57079632679" effort="2" velocity="2.0"/>
  </joint>
  <joint name="FFJ2" type="revolute">
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <parent link="ffproximal"/>
    <child link="ffmiddle"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.57079632679" effort="2" velocity="2.0"/>
  </joint>
  <joint name="FFJ1" type="revolute">
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <parent link="ffmiddle"/>
    <child link="ffdistal"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.57079632679" effort="2" velocity="2.0"/>
  </joint>
  <joint name="FFtip" type="fixed">
    <origin xyz="0 0 0.026" rpy="0 0 0"/>
    <parent link="ffdistal"/>
    <child link="fftip"/>
  </joint>
  <joint name="MFJ4" type="revolute">
    <origin xyz="0.011 0 0.099" rpy="0 0 0"/>
    <parent link="palm"/>
    <child link="mfknuckle"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.349065850399" upper="0.349065850399" effort="2" velocity="2.0"/>
  </joint>
  <joint name="MFJ3" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="mfknuckle"/>
    <child link="mfproximal"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799387799" upper="1.57079632679" effort="2" velocity="2.0"/>
  </joint>
  <joint name="MFJ2" type="revolute">
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <parent link="mfproximal"/>
    <child link="mfmiddle"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.57079632679" effort="2" velocity="2.0"/>
  </joint>
  <joint name="MFJ1" type="revolute">
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <parent link="mfmiddle"/>
    <child link="mfdistal"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.57079632679" effort="2" velocity="2.0"/>
  </joint>
  <joint name="MFtip" type="fixed">
    <origin xyz="0 0 0.026" rpy="0 0 0"/>
    <parent link="mfdistal"/>
    <child link="mftip"/>
  </joint>
  <joint name="RFJ4" type="revolute">
    <origin xyz="-0.011 0 0.095" rpy="0 0 0"/>
    <parent link="palm"/>
    <child link="rfknuckle"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.349065850399" upper="0.349065850399" effort="2" velocity="2.0"/>
  </joint>
  <joint name="RFJ3" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="rfknuckle"/>
    <child link="rfproximal"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799387799" upper="1.57079632679" effort="2" velocity="2.0"/>
  </joint>
  <joint name="RFJ2" type="revolute">
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <parent link="rfproximal"/>
    <child link="rfmiddle"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.57079632679" effort="2" velocity="2.0"/>
  </joint>
  <joint name="RFJ1" type="revolute">
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <parent link="rfmiddle"/>
    <child link="rfdistal"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.57079632679" effort="2" velocity="2.0"/>
  </joint>
  <joint name="RFtip" type="fixed">
    <origin xyz="0 0 0.026" rpy="0 0 0"/>
    <parent link="rfdistal"/>
    <child link="rftip"/>
  </joint>
  <joint name="LFJ5" type="revolute">
    <origin xyz="-0.033 0 0.02071" rpy="0 -0.9599 0"/>
    <parent link="palm"/>
    <child link="lfmetacarpal"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.785398163397" effort="2" velocity="2.0"/>
  </joint>
  <joint name="LFJ4" type="revolute">
    <origin xyz="0.05397275 0 0.03779463" rpy="0 0.9599 0"/>
    <parent link="lfmetacarpal"/>
    <child link="lfknuckle"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.349065850399" upper="0.349065850399" effort="2" velocity="2.0"/>
  </joint>
  <joint name="LFJ3" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="lfknuckle"/>
    <child link="lfproximal"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799387799" upper="1.57079632679" effort="2" velocity="2.0"/>
  </joint>
  <joint name="LFJ2" type="revolute">
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <parent link="lfproximal"/>
    <child link="lfmiddle"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.57079632679" effort="2" velocity="2.0"/>
  </joint>
  <joint name="LFJ1" type="revolute">
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <parent link="lfmiddle"/>
    <child link="lfdistal"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.57079632679" effort="2" velocity="2.0"/>
  </joint>
  <joint name="LFtip" type="fixed">
    <origin xyz="0 0 0.026" rpy="0 0 0"/>
    <parent link="lfdistal"/>
    <child link="lftip"/>
  </joint>
  <joint name="THJ5" type="revolute">
    <origin xyz="0.034 -0.00858 0.029" rpy="-0.785398163397 0 -1.57079632679"/>
    <parent link="palm"/>
    <child link="thbase"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.0471975512" upper="1.0471975512" effort="5.0" velocity="4.0"/>
  </joint>
  <joint name="THJ4" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="thbase"/>
    <child link="thproximal"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="1.2217304764" effort="3" velocity="4.0"/>
  </joint>
  <joint name="THJ3" type="revolute">
    <origin xyz="0 0 0.038" rpy="0 0 0"/>
    <parent link="thproximal"/>
    <child link="thhub"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.209439510239" upper="0.209439510239" effort="2.0" velocity="4.0"/>
  </joint>
  <joint name="THJ2" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="thhub"/>
    <child link="thmiddle"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.698131700798" upper="0.698131700798" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="THJ1" type="revolute">
    <origin xyz="0 0 0.032" rpy="0 0 0"/>
    <parent link="thmiddle"/>
    <child link="thdistal"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799387799" upper="1.57079632679" effort="1.0" velocity="4.0"/>
  </joint>
  <joint name="THtip" type="fixed">
    <origin xyz="0 0 0.0275" rpy="0 0 0"/>
    <parent link="thdistal"/>
    <child link="thtip"/>
  </joint>
</robot>
