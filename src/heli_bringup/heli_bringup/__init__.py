"""Parameter files, graph launcher, rosbag2 recorder and offline review report."""
