# hil_node (heli_model_sim; firmware in the loop, issue 22) params file: only what differs from the
# code's defaults (SPECS in hil_node.py: link /tmp/heli_hil_tty, the firmware/build/heli_rig.elf,
# dt 2 ms, chunk_s 1 ms, rt_priority 10, hold_s 2 s, ...). Load with
#   hil_node --ros-args --params-file share/heli_model_sim/config/hil.yaml
# launch_rig --hil loads it and sets link and calibration_file for the run.
/**:
  ros__parameters: {}
