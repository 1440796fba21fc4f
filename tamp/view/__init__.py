"""The plan viewer: a three.js page (one self-contained HTML file) of a plan, a scene or an
object, written by ``tamp view --html`` or served on localhost by ``tamp view``.

* :mod:`tamp.view.scene`: the :class:`~tamp.view.scene.ViewerScene` built from a plan or a
  scene file (bodies, meshes, poses per time sample, key poses);
* :mod:`tamp.view.overlays`: the grasp and placement layers from the mid-level planners;
* :mod:`tamp.view.objects`: one object's grasps and placements;
* :mod:`tamp.view.page`: the HTML page; :mod:`tamp.view.server`: serving it;
* :mod:`tamp.view.geometry`: meshes of pinocchio / coal geometries, decimation.

The package imports nothing heavy itself: import the submodules.
"""

__all__: list[str] = []
