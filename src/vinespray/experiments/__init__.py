"""Experiments built on the controller: vinespray beside today's sprayers (:mod:`.compare`,
with the baselines of :mod:`.baselines`) and the paper's Figure 5 (:mod:`.figure5`). They
compute; :mod:`vinespray.report` writes their results."""
