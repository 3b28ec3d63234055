<launch>
  <!-- Real Spheros through sphero_ros's driver, with driftlab's sphero_main and sphero_calc:

         roslaunch driftlab real.launch robots:="[GPR, WBR]" learner:=aia

       Needs sphero_ros (github.com/mmwise/sphero_ros, package sphero_node) built in a catkin
       workspace on ROS_PACKAGE_PATH, and a tracker that publishes each robot's camera position
       on /<ns>/position (geometry_msgs/PointStamped, arena px, 4 px/cm, origin top-left,
       header.stamp = the frame's time).  driftlab's tracking node has no camera source yet
       (track:=true tracking_source:=NAME once it has).

       One <include> of sphero.launch per robot: edit the list below to match `robots`
       (lower-case names).  The drivers stop their robots when they shut down, and after
       cmd_vel_timeout without a command (sphero_calc stopped, the master gone). -->
  <arg name="robots" default="[GPR, WBR]"/>
  <arg name="floor" default="carpet"/>
  <arg name="learner" default="atc"/>
  <arg name="alpha" default=""/>
  <arg name="training_size" default=""/>
  <arg name="update_distance" default=""/>
  <arg name="radius" default=""/>
  <arg name="min_speed" default=""/>
  <arg name="max_speed" default=""/>
  <arg name="periodic_calibration" default=""/>
  <arg name="model_dir" default=""/>
  <arg name="trajectory" default="default"/>
  <arg name="track" default="false"/>
  <arg name="tracking_source" default="sim"/>

  <rosparam param="robots" subst_value="true">$(arg robots)</rosparam>
  <param name="floor" value="$(arg floor)"/>
  <param name="use_sim_time" value="false"/>

  <include file="$(find driftlab)/launch/sphero.launch"><arg name="robot" value="gpr"/></include>
  <include file="$(find driftlab)/launch/sphero.launch"><arg name="robot" value="wbr"/></include>
  <include file="$(find driftlab)/launch/driftlab.launch" pass_all_args="true"/>
</launch>
