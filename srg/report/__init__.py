"""The reports, computed from the episodes files alone.

- `srg.report.table`: the table model (`Table`, `Cell`): every cell of one (preset, simulator,
  split) with its interval; all that the claims (`srg.claims`) read.
- `srg.report.render`: table1.md, the CSVs, table1.tex and claims.md written from it.
- `srg.report.agreement` and `srg.report.paper`: how far curves and rankings agree, and Table 1
  against the paper's.
- `srg.report.plots`: the figures.
- `srg.report.table1`: `srg report` of one simulator (`report`); `srg.report.crosssim`: `srg
  report --crosssim` (`crosssim_report`).
"""
