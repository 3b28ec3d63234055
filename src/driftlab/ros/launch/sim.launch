<launch>
  <!-- N simulated Spheros (one sim_sphero node serves them all) and driftlab's nodes, on
       simulated time:

         roslaunch driftlab sim.launch robots:="[GPR, WBR, OBO]" floor:=carpet learner:=aia time_scale:=4

       Robots are names of driftlab's fleet (GPR, PGW, WBR, GGY, GWP, OBO, OOP, YRB); each one's
       topics are in its namespace, /sphero_gpr/cmd_vel, ...  Every argument of driftlab.launch
       (learner, alpha, training_size, update_distance, radius, min_speed, max_speed,
       periodic_calibration, model_dir, trajectory) can be given too. -->
  <arg name="robots" default="[GPR, WBR]"/>
  <arg name="floor" default="carpet"/>              <!-- ideal, pvc, mat, carpet -->
  <arg name="time_scale" default="1.0"/>            <!-- simulated seconds per wall second -->
  <arg name="seed" default="0"/>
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

  <rosparam param="robots" subst_value="true">$(arg robots)</rosparam>
  <param name="floor" value="$(arg floor)"/>
  <param name="use_sim_time" value="true"/>

  <node pkg="driftlab" type="driftlab_node" name="sim_sphero" args="sim_sphero" output="screen" required="true">
    <param name="time_scale" type="double" value="$(arg time_scale)"/>
    <param name="seed" type="int" value="$(arg seed)"/>
  </node>
  <include file="$(find driftlab)/launch/driftlab.launch" pass_all_args="true"/>
</launch>
