"""Maintenance and reporting tools, run as modules:

* ``python -m drake_vic.tools.make_ur5e_urdf`` writes ``models/ur5e.urdf`` from UR's DH
  parameters;
* ``python -m drake_vic.tools.microbench`` times one control cycle of each system alone;
* ``python -m drake_vic.tools.results_table RUN_DIR ...`` prints the README's results table.
"""
