"""The plan viewer: a three.js page (one self-contained HTML file) of a plan, a scene or an
object, written by ``tamp view --html`` or served on localhost by ``tamp view``.

* :mod:`tamp.tools.view.scene`: the :class:`~tamp.tools.view.model.ViewerScene` built from a plan or a
  scene file (bodies, meshes, poses per time sample, key poses);
* :mod:`tamp.tools.view.model`: what a scene holds (meshes, bodies, tracks, key poses, lines,
  labels, camera); :mod:`tamp.tools.view.timeline`: the time samples of a plan;
  :mod:`tamp.tools.view.robot`: the robot's tracks and bodies; :mod:`tamp.tools.view.camera`: the
  default and key pose views;
* :mod:`tamp.tools.view.overlays`: the grasp and placement layers from the mid-level planners;
* :mod:`tamp.tools.view.objects`: one object's grasps and placements;
* :mod:`tamp.tools.view.page`: the HTML page; :mod:`tamp.tools.view.server`: serving it;
* :mod:`tamp.tools.view.geometry`: meshes of pinocchio / coal geometries, decimation.

The package imports nothing heavy itself: import the submodules.
"""

__all__: list[str] = []
