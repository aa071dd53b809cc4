"""Deployment: one episode through the real ROS 2 graph (``marsnav deploy``) and its plots.

The package imports nothing itself, so that the ROS nodes' core (:mod:`marsnav.deploy.core`) and
``marsnav plot`` load only what they use; the graph orchestrator is
:func:`marsnav.deploy.orchestrator.run_deployment`.
"""
