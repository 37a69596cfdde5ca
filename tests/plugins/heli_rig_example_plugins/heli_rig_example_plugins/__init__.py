"""Example plug-ins of the heli rig roles (see ../setup.py): each is one module here and one
entry-point line there; nothing in the heli rig workspace names them."""
