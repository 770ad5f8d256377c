"""augstudy's experiment system: grids, launcher, results database, analysis and reports."""
