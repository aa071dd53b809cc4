"""marsnav: safe rover navigation on a 25 x 25 m Mars map.

``import marsnav`` registers ``gymnasium.make("marsnav/MarsRover-v0")``. Subpackages: ``env``
(rules, scenarios, single and batched env), ``safety`` (CBF-QP filter), ``controllers`` (heading
and nominal controllers, deployment kinematics), ``policy`` (training, export, loading),
``verification`` (campaigns, oracle, statistics), ``sdf`` and ``sim`` (world file, MuJoCo physics).
"""

from marsnav.env.registration import register as _register

__version__ = "0.1.0"

_register()
