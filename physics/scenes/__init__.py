"""Catapult scenes: a geometry, a pull, a release and a flight, as one ``launch``.

Every scene implements the :class:`~physics.scenes.base.Scene` protocol, with parameters
derived from :class:`~physics.scenes.base.SceneParams`, and is registered here by name
(:data:`SCENES`, :func:`get_scene`): ``"beam"`` (:mod:`physics.scenes.beam`, the seed's part 1)
and ``"y"`` (:mod:`physics.scenes.ycatapult`, the Y catapult).
"""

from physics.scenes.base import SCENES, Launch, Scene, SceneParams, get_scene, register_scene
from physics.scenes.beam import BeamCatapult
from physics.scenes.ycatapult import YCatapult

register_scene(BeamCatapult)
register_scene(YCatapult)

__all__ = ["SCENES", "Launch", "Scene", "SceneParams", "get_scene", "register_scene"]
