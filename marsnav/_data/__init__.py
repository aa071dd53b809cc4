"""The data marsnav ships, found with :mod:`importlib.resources` (read it through
:mod:`marsnav.resources`, never by path).

``models/`` (the exported policies: ``.npz`` + ``.json`` metadata, the SB3 ``.zip``, training
curves and evaluations), ``sdf/`` (the shipped world, Gazebo Harmonic and Fortress flavours),
``configs/`` (configuration files) and ``ros_nodes/`` (the ament_python package ``marsnav_ros``,
which ``marsnav deploy`` builds with colcon). In a checkout these are links to the top-level
folders of the same names (an editable install reads the checkout's files); a wheel or an sdist
holds copies.
"""
