# estimator_node (executable alias cekf_node) params file: only what differs from the code's defaults
# (heli_estimator.base.CommonConfig and each registered implementation's config block; README.md
# "Estimators"). The default estimator.type is eskf (error-state filter, tuned on the tuning seeds of
# bench/estimator_family.py only); thesis.yaml selects the thesis' cekf with its annex III values.
# Every parameter with its default, range and meaning: `python -m heli_estimator.registry`
# (or `ros2 param describe /heli/cekf NAME` on a running node).
/**:
  ros__parameters: {}
