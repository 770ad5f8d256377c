"""Pure analysis functions over arrays and DataFrames (rliable style: shapes documented)."""
