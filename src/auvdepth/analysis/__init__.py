"""Analysis: loop frequency responses and stability margins with the exact time delay, and
the analysis of a vehicle's depth model."""
