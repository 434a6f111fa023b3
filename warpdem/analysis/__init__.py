"""Analysis of outputs: coarse graining, fields, tables."""
