<?xml version="1.0"?>
<!-- A toy quadruped with round numbers: 10 kg base, 1 kg thighs and shanks at mid-length, legs 0.2 + 0.2 m. -->
<robot name="toy_quadruped">
  <link name="base"><inertial><origin xyz="0 0 0.01"/><mass value="10"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <link name="LF_HIP"><inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="LF_HAA" type="revolute"><parent link="base"/><child link="LF_HIP"/><origin xyz="0.3 0.1 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="40" velocity="10"/></joint>
  <link name="LF_THIGH"><inertial><origin xyz="0 0 -0.1"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="LF_HFE" type="revolute"><parent link="LF_HIP"/><child link="LF_THIGH"/><origin xyz="0 0.05 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="40" velocity="10"/></joint>
  <link name="LF_SHANK"><inertial><origin xyz="0 0 -0.1"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="LF_KFE" type="revolute"><parent link="LF_THIGH"/><child link="LF_SHANK"/><origin xyz="0 0 -0.2"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="40" velocity="10"/></joint>
  <link name="LF_FOOT"/>
  <joint name="LF_SHANK_TO_FOOT" type="fixed"><parent link="LF_SHANK"/><child link="LF_FOOT"/><origin xyz="0 0 -0.2"/></joint>
  <link name="LH_HIP"><inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="LH_HAA" type="revolute"><parent link="base"/><child link="LH_HIP"/><origin xyz="-0.3 0.1 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="40" velocity="10"/></joint>
  <link name="LH_THIGH"><inertial><origin xyz="0 0 -0.1"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="LH_HFE" type="revolute"><parent link="LH_HIP"/><child link="LH_THIGH"/><origin xyz="0 0.05 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="40" velocity="10"/></joint>
  <link name="LH_SHANK"><inertial><origin xyz="0 0 -0.1"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="LH_KFE" type="revolute"><parent link="LH_THIGH"/><child link="LH_SHANK"/><origin xyz="0 0 -0.2"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="40" velocity="10"/></joint>
  <link name="LH_FOOT"/>
  <joint name="LH_SHANK_TO_FOOT" type="fixed"><parent link="LH_SHANK"/><child link="LH_FOOT"/><origin xyz="0 0 -0.2"/></joint>
  <link name="RF_HIP"><inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="RF_HAA" type="revolute"><parent link="base"/><child link="RF_HIP"/><origin xyz="0.3 -0.1 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="40" velocity="10"/></joint>
  <link name="RF_THIGH"><inertial><origin xyz="0 0 -0.1"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="RF_HFE" type="revolute"><parent link="RF_HIP"/><child link="RF_THIGH"/><origin xyz="0 -0.05 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="40" velocity="10"/></joint>
  <link name="RF_SHANK"><inertial><origin xyz="0 0 -0.1"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="RF_KFE" type="revolute"><parent link="RF_THIGH"/><child link="RF_SHANK"/><origin xyz="0 0 -0.2"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="40" velocity="10"/></joint>
  <link name="RF_FOOT"/>
  <joint name="RF_SHANK_TO_FOOT" type="fixed"><parent link="RF_SHANK"/><child link="RF_FOOT"/><origin xyz="0 0 -0.2"/></joint>
  <link name="RH_HIP"><inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="RH_HAA" type="revolute"><parent link="base"/><child link="RH_HIP"/><origin xyz="-0.3 -0.1 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="40" velocity="10"/></joint>
  <link name="RH_THIGH"><inertial><origin xyz="0 0 -0.1"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="RH_HFE" type="revolute"><parent link="RH_HIP"/><child link="RH_THIGH"/><origin xyz="0 -0.05 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="40" velocity="10"/></joint>
  <link name="RH_SHANK"><inertial><origin xyz="0 0 -0.1"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="RH_KFE" type="revolute"><parent link="RH_THIGH"/><child link="RH_SHANK"/><origin xyz="0 0 -0.2"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="40" velocity="10"/></joint>
  <link name="RH_FOOT"/>
  <joint name="RH_SHANK_TO_FOOT" type="fixed"><parent link="RH_SHANK"/><child link="RH_FOOT"/><origin xyz="0 0 -0.2"/></joint>
</robot>
