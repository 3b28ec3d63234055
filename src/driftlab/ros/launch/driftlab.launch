<launch>
  <!-- driftlab's tracking, sphero_main and sphero_calc nodes for the robots of /robots.
       Included by sim.launch and real.launch; an empty argument leaves the node's default
       (in brackets: the thesis's values, Table 6.1). -->
  <arg name="learner" default="atc"/>               <!-- default, atc, aia or iam -->
  <arg name="alpha" default=""/>                    <!-- aia 0.5, iam 0.1 -->
  <arg name="training_size" default=""/>            <!-- atc: 30 -->
  <arg name="update_distance" default=""/>          <!-- u [50] px -->
  <arg name="radius" default=""/>                   <!-- r [50] px -->
  <arg name="min_speed" default=""/>                <!-- [10] -->
  <arg name="max_speed" default=""/>                <!-- [60] -->
  <arg name="periodic_calibration" default=""/>     <!-- [false] -->
  <arg name="model_dir" default=""/>                <!-- [$ROS_HOME/driftlab] -->
  <arg name="trajectory" default="default"/>        <!-- or a CSV file with columns x_px,y_px -->
  <arg name="track" default="true"/>                <!-- false: another tracker publishes /<ns>/position -->
  <arg name="tracking_source" default="sim"/>     <!-- camera: driftlab's OpenCV tracker -->
  <arg name="camera" default="0"/>                  <!-- camera index, video file or image folder -->
  <arg name="robots_file" default=""/>              <!-- the robots file (each robot's LED colour) -->

  <node if="$(arg track)" pkg="driftlab" type="driftlab_node" name="tracking" args="tracking" output="screen">
    <param name="source" value="$(arg tracking_source)"/>
    <param name="camera" value="$(arg camera)"/>
    <param name="robots_file" value="$(arg robots_file)"/>
  </node>
  <node pkg="driftlab" type="driftlab_node" name="sphero_main" args="sphero_main" output="screen">
    <param name="trajectory" value="$(arg trajectory)"/>
  </node>
  <node pkg="driftlab" type="driftlab_node" name="sphero_calc" args="sphero_calc" output="screen">
    <param name="learner" value="$(arg learner)"/>
    <param if="$(eval alpha != '')" name="alpha" type="double" value="$(arg alpha)"/>
    <param if="$(eval training_size != '')" name="training_size" type="int" value="$(arg training_size)"/>
    <param if="$(eval update_distance != '')" name="update_distance" type="double" value="$(arg update_distance)"/>
    <param if="$(eval radius != '')" name="radius" type="double" value="$(arg radius)"/>
    <param if="$(eval min_speed != '')" name="min_speed" type="double" value="$(arg min_speed)"/>
    <param if="$(eval max_speed != '')" name="max_speed" type="double" value="$(arg max_speed)"/>
    <param if="$(eval periodic_calibration != '')" name="periodic_calibration" type="bool"
           value="$(arg periodic_calibration)"/>
    <param if="$(eval model_dir != '')" name="model_dir" value="$(arg model_dir)"/>
  </node>
</launch>
