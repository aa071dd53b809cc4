"""Deployment: one episode through the real ROS 2 graph (``marsnav deploy``) and its plots.

The package imports nothing itself, so that each ROS node loads only the logic it uses and
``marsnav plot`` only what it uses. The nodes' logic, without ROS, one idea per module:

* :mod:`~marsnav.deploy.params`: the nodes' parameters, their defaults and validation;
* :mod:`~marsnav.deploy.graph_guard`: who may publish on the rover's command topics;
* :mod:`~marsnav.deploy.watchdogs`: stale input, missed cycles, the stale command's safety stop
  (all the ``command_watchdog`` node needs besides the two above);
* :mod:`~marsnav.deploy.quaternion`: yaw <-> the messages' quaternions;
* :mod:`~marsnav.deploy.obstacles`: the ``obstacle_detector``'s reading;
* :mod:`~marsnav.deploy.scenario`: the scenario of a run, from its world file (checked) or JSON;
* :mod:`~marsnav.deploy.policy`: the deployed policy (baseline or exported ``.npz``);
* :mod:`~marsnav.deploy.motion`: ``motion_command``'s control cycle (the control stack);
* :mod:`~marsnav.deploy.simcore`: the ``sim`` node's episode (the plants of F1 and F2).

The graph orchestrator is :func:`marsnav.deploy.orchestrator.run_deployment`.
"""
