<launch>
  <!-- Real Spheros through sphero_ros's driver, with driftlab's sphero_main and sphero_calc:

         roslaunch driftlab real.launch robots:="[GPR, WBR]" learner:=aia camera:=0 robots_file:=robots.toml

       Needs sphero_ros (github.com/mmwise/sphero_ros, package sphero_node) built in a catkin
       workspace on ROS_PACKAGE_PATH.  driftlab's tracking node runs its OpenCV tracker on the
       camera (each robot told apart by its colour in robots_file); with track:=false another
       tracker must publish each robot's position on /<ns>/position (geometry_msgs/PointStamped,
       arena px, 4 px/cm, origin top-left, header.stamp = the frame's time).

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
  <arg name="track" default="true"/>
  <arg name="tracking_source" default="camera"/>
  <arg name="camera" default="0"/>
  <arg name="robots_file" default=""/>

  <rosparam param="robots" subst_value="true">$(arg robots)</rosparam>
  <param name="floor" value="$(arg floor)"/>
  <param name="use_sim_time" value="false"/>

  <include file="$(find driftlab)/launch/sphero.launch"><arg name="robot" value="gpr"/></include>
  <include file="$(find driftlab)/launch/sphero.launch"><arg name="robot" value="wbr"/></include>
  <include file="$(find driftlab)/launch/driftlab.launch" pass_all_args="true"/>
</launch>
