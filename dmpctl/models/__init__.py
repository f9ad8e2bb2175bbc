"""The learned model of each space as a typed object: one module per space, each with its fit and its generate.

=========  ============================================================================================
``joint``  the thesis's chain: task-space fit → IK of the equivalent trajectory → joint DMP (:mod:`.joint`)
``task``   position + orientation DMPs in the base frame, IK along each generated path (:mod:`.task`)
``raw``    one DMP per CSV column, no kinematics (:mod:`.raw`)
``spd``    a profile of SPD matrices (:mod:`.spd`)
=========  ============================================================================================

Each module defines ``MODEL``, a :class:`~dmpctl.models.base.Model` subclass (found by
:func:`~dmpctl.models.base.model_class`). Adding a space is one module
here, its name in :data:`SPACES` and its ``dmps`` entry in ``schemas/model.schema.json``.
"""

from __future__ import annotations

#: The model spaces, in the order ``fit --space`` lists them.
SPACES = ("joint", "task", "raw", "spd")
#: The default space of ``fit``: the task-space chain keeps the demonstrated approach's shape relative to every
#: hole in all three axes (0 mm vertical warp, against up to 11 mm for the joint chain at 150 mm) and inserted
#: more on 9 of 10 simulated robots (BENCHMARKS.md, "Defaults decided by study"). The thesis's chain is
#: ``fit --space joint``.
DEFAULT_SPACE = "task"
#: The default forcing-term scaling of ``fit`` (docs/design/results.md, "The default that inserts"): ``none`` keeps the
#: demonstrated final descent whatever the new goal; the thesis's ``g-y0`` is ``fit --scaling g-y0``.
DEFAULT_SCALING = "none"
