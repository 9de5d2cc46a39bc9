"""The experiment: scenarios (typed YAML), the closed-loop diagram of paper Fig. 1, a run and
its log, the metrics of ``summary.json`` and the Fig. 3 panels."""
