<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS defaults of the suite's processes (ros_env sets FASTRTPS_DEFAULT_PROFILES_FILE to
     this file unless a profiles file is already set; ROS QoS from the code still apply).
     Reliable writers announce what they sent every 50 ms instead of Fast DDS's 3 s: after a cut
     link, a reliable reader (the recorder, a live reader; the loop's own readers are
     BEST_EFFORT, runtime.LOOP_INPUT_QOS) learns of the samples it missed at the next heartbeat,
     and until it has them (or they are past its depth) it is handed nothing newer. Measured
     when the loop's readers were reliable, after a 1 s cut between two network namespaces
     (test_link_faults): the plant's first fresh command came, at 250 Hz: 1.03-1.08 s after the
     link's return with 3 s, 0.032 s with 20 ms, 0.040 s with 50 ms, 0.085 s with 100 ms; at
     500 Hz: 0.067 s with 3 s, 0.094 with 50 ms, 0.098 with 100 ms, and with 20 ms the plant
     itself fell behind during the cut (136-162 samples in 1 s, twice). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="tail_buffet_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
