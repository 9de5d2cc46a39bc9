"""The controller of paper Fig. 1: five Drake systems and the Drake-free maths under them.

``periodic_dmp`` (PeriodicDMP), ``afo`` (AFO), ``autonomy_regulator`` (AutonomyRegulator),
``tank_qp`` (TankQP), ``fdcc`` (FDCC), the F/T conditioning and fault detector
(``wrench_conditioning``), the pose maths (``pose_math``) and the five wired together for any
cell that offers a UR5e's ports (``controller``). Nothing here imports :mod:`drake_vic.sim`
or :mod:`drake_vic.experiment` (``tests/test_layout.py``).
"""
