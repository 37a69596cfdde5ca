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

  heartbeatPeriod: how often a reliable writer with unacknowledged samples tells its readers which
  samples it holds; a reader asks (NACK) for what it missed only then. Fast DDS's default, 3 s, is
  longer than a whole lockstep run at ~29x (60 s of sim in ~2 s): a recorder stopped for 1 s
  (SIGSTOP; its shared-memory port holds 512 messages by default: full within ms) saw the samples it missed resent
  too late: they had left the writer's 2000-sample history (lost, ERROR) or the run ended before the
  repair (the bag's tail missing). bench/bench_recorder_stall.py with stall-sim 30 (the recorder
  stopped for 30 sim s, 1500 samples per topic, whatever the loop's speed): 3 s failed 6 of 9 runs
  (8-22 samples lost or a short bag), 100 ms none of 14. 100 ms wall is 2.9 s of sim at 29x; the
  writers of a lockstep run send a heartbeat (one small message, one timer wake-up) 10 times a
  second each: nothing next to their 1450 samples a second (bench_bringup: no loss of loop speed).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="heli_rig_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
      <nackSupressionDuration><sec>0</sec><nanosec>20000000</nanosec></nackSupressionDuration>
    </times>
  </data_writer>
</profiles>
