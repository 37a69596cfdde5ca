# pid_node in the fig. 4.13 scenario: the stepped reference profile of fig. 4.13 timed on
# the ROS (sim) clock from the first attitude estimate. Gains: heli_controller's pid.yaml
# (thesis table 4.6), loaded before this file.
/**:
  ros__parameters:
    reference.profile: fig_4_13
