<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults of every heli rig process (heli_msgs_py.dds: FASTRTPS_DEFAULT_PROFILES_FILE,
  set by launch_rig, the tests' harness and scripts/env.sh unless you set your own file).
  rmw_fastrtps applies the ROS QoS of each publisher and subscription (reliability, history,
  depth, durability: heli_msgs_py.qos) on top of these, so only what ROS QoS does not set is here.

  nackSupressionDuration: how long a reliable writer ignores NACKs for a sample it has just sent.
  Fast DDS's default, 0, arms a timer per sample and per reliable reader that fires at once: one
  wake-up of the writer process's event thread (and one preemption of the publishing thread) per
  reader of every message, 7.9 per sample in the estimator of a lockstep run (launch_rig, issue 26).
  20 ms (one sample period at real time) lets one timer cover every sample sent meanwhile: 0.5 per
  sample, the loop's nodes use 15-20 % less CPU per sample. A sample lost on the way is resent
  at most 20 ms later than with 0 (the resend waits for the reader's NACK after a heartbeat anyway).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="heli_rig_writer" is_default_profile="true">
    <times>
      <nackSupressionDuration><sec>0</sec><nanosec>20000000</nanosec></nackSupressionDuration>
    </times>
  </data_writer>
</profiles>
