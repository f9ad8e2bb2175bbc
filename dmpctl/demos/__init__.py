"""Demonstrations as every fit reads them: task-space tables from joints and wrenches (:mod:`.taskspace`) and
the loaders that put a demonstration CSV on the uniform 100 Hz grid (:mod:`.load`)."""

#: The columns of a task-space table (schemas/taskspace.schema.json), here where importing them costs nothing.
POSITION = ("x", "y", "z")
QUAT = ("qw", "qx", "qy", "qz")
EULER = ("rx", "ry", "rz")
FORCES = ("fx", "fy", "fz")
WRENCH = ("fx", "fy", "fz", "tx", "ty", "tz")
