# The reference IOC statement, max over 0 <= w <= 1 by a constrained gradient
# method. Degenerate with zero desired values (DESIGN.md section 4); shipped
# for comparison.
name: reference
