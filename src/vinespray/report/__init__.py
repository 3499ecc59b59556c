"""Reports: the paper's figures and tables, run reports.

The paper's Figure 5 and Table 1: :func:`vinespray.report.figure5.write_figure5`.
"""
