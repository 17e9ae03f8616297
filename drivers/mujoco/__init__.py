"""The MuJoCo model of the gripper: its objects (:mod:`.objects`, plain data: no mujoco), the
scene built from the parameter set (:mod:`.scene`), the sim driver behind the driver interface
(:mod:`.driver`) and the ground truth kept from the controllers (:mod:`.evaluator`).

The experiment bench (:mod:`seagrip.sim`) is built on top of this package; nothing here imports
it. Importing the package imports nothing (so :mod:`.objects` does not load mujoco).
"""
