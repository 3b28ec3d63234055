<?xml version="1.0"?>
<!-- driftlab's ROS nodes as a ROS package, so that roslaunch finds them (pkg="driftlab"):
     put this directory on ROS_PACKAGE_PATH (see README.md). -->
<package format="2">
  <name>driftlab</name>
  <version>0.1.0</version>
  <description>Learn and correct the motion error of Sphero robots under an overhead camera (ROS 1 nodes).</description>
  <maintainer email="driftlab@localhost">driftlab</maintainer>
  <license>MIT</license>
  <exec_depend>rospy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
</package>
